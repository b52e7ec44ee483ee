//! sensor_ingest: raw sensor streams in, validated, time-aligned, posed frames out.
