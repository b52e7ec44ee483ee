//! Typed ports: a publish-subscribe service for the data plus an event service of the same name,
//! so that a subscriber can sleep in a WaitSet and be woken by the publisher's notification.
//!
//! Fixed messages travel as `M`; large payloads as a user header `M` followed by a slice of
//! `M::Element`, written once by the producer in shared memory and read in place by every consumer.
//! On receipt the subscriber checks the schema version and that the slice length matches what the
//! header's layout fields promise; anything else is refused with a [`Refusal`] instead of misread.

use core::any::TypeId;
use core::mem::MaybeUninit;
use std::collections::VecDeque;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher as IoxPublisher;
use iceoryx2::port::subscriber::Subscriber as IoxSubscriber;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use iceoryx2::sample_mut_uninit::SampleMutUninit;
use iceoryx2::service::port_factory::{event, publish_subscribe};
use ipc_types::{Message, MsgHeader, SliceMessage, corrupt_mode};

use crate::faults::{self, Action, Rng};

/// The topics this process has sent on since [`take_sent_topics`] was last called, as a set
/// of [`crate::topics::topic_bit`]s (the lock-step clock's test of whether a step can have left
/// anything in someone's queue).
static SENT_TOPICS: AtomicU64 = AtomicU64::new(0);

/// Takes the set of topics sent on since the previous call.
pub fn take_sent_topics() -> u64 {
    SENT_TOPICS.swap(0, Ordering::Relaxed)
}

fn count_sent(bit: u64) {
    if bit != 0 {
        SENT_TOPICS.fetch_or(bit, Ordering::Relaxed);
    }
}

/// Event id publishers notify with when new data is available.
const EVENT_DATA: usize = 1;
/// Event id fired when a dead publisher's node is cleaned up.
const EVENT_PUBLISHER_DEAD: usize = 2;

/// Quality of service of one topic. Every port of a topic must use the same values.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    pub max_publishers: usize,
    pub max_subscribers: usize,
    /// Samples a subscriber queues; the oldest is dropped when full (safe overflow).
    pub buffer: usize,
    /// Samples a late subscriber receives on connect.
    pub history: usize,
    /// Samples a subscriber may hold at once.
    pub borrowed: usize,
    pub max_nodes: usize,
    /// Slice length the publisher's first segment is sized for; it grows by powers of two.
    pub initial_max_len: usize,
}

impl Default for Qos {
    fn default() -> Self {
        Self {
            max_publishers: 2,
            max_subscribers: 8,
            buffer: 2,
            history: 0,
            borrowed: 2,
            max_nodes: 16,
            initial_max_len: 1,
        }
    }
}

impl Qos {
    /// Default QoS with the slice sized for `len` elements up front.
    pub fn sized(len: usize) -> Self {
        Self {
            initial_max_len: len.max(1),
            ..Self::default()
        }
    }
}

/// Why a port could not be created.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PortError {
    /// The topic name is not a valid iceoryx2 service name.
    #[error("topic {topic:?}: invalid name")]
    InvalidTopic { topic: String },
    /// The topic exists with another payload type, size or alignment.
    #[error(
        "topic {topic:?}: exists with a different message type (this side expects {expected}); \
         refusing to read it as {expected}"
    )]
    IncompatibleType { topic: String, expected: String },
    /// The topic exists with QoS this port cannot accept (buffer, publishers, overflow...).
    #[error("topic {topic:?}: cannot open: {detail}")]
    Open { topic: String, detail: String },
    /// Creating the publisher, subscriber, notifier or listener failed.
    #[error("topic {topic:?}: cannot create {what}: {detail}")]
    Create {
        topic: String,
        what: &'static str,
        detail: String,
    },
}

/// Why a send failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SendError {
    /// No shared memory sample could be loaned (all in flight, or out of memory).
    #[error("topic {topic:?}: loan failed: {detail}")]
    Loan { topic: String, detail: String },
    /// Delivery failed.
    #[error("topic {topic:?}: send failed: {detail}")]
    Send { topic: String, detail: String },
    /// The slice has another length than the header promises.
    #[error("topic {topic:?}: payload has {got} elements, header promises {expected}")]
    LengthMismatch {
        topic: String,
        got: usize,
        expected: usize,
    },
}

/// Why a received message was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum Refusal {
    /// The header carries another schema version than this build reads.
    #[error("schema version {got}, this build reads version {expected}")]
    SchemaVersion { got: u32, expected: u32 },
    /// The slice has another length than the header's layout fields promise.
    #[error("payload of {got} elements, header promises {expected}")]
    Length { got: usize, expected: usize },
}

/// Why a receive failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ReceiveError {
    /// The message was refused; the subscriber dropped it and can keep receiving.
    #[error("topic {topic:?}: refused message: {refusal}")]
    Refused { topic: String, refusal: Refusal },
    /// The transport failed.
    #[error("topic {topic:?}: receive failed: {detail}")]
    Transport { topic: String, detail: String },
}

fn service_name(topic: &str) -> Result<ServiceName, PortError> {
    ServiceName::new(topic).map_err(|_| PortError::InvalidTopic {
        topic: topic.to_owned(),
    })
}

fn map_open_error(
    topic: &str,
    expected: &str,
    e: iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenOrCreateError,
) -> PortError {
    use iceoryx2::service::builder::publish_subscribe::{
        PublishSubscribeOpenError as O, PublishSubscribeOpenOrCreateError as E,
    };
    match e {
        E::PublishSubscribeOpenError(O::IncompatibleTypes) => PortError::IncompatibleType {
            topic: topic.to_owned(),
            expected: expected.to_owned(),
        },
        other => PortError::Open {
            topic: topic.to_owned(),
            detail: format!("{other:?}"),
        },
    }
}

fn open_events(
    node: &Node<ipc::Service>,
    topic: &str,
    qos: &Qos,
) -> Result<event::PortFactory<ipc::Service>, PortError> {
    node.service_builder(&service_name(topic)?)
        .event()
        .max_notifiers(qos.max_publishers)
        .max_listeners(qos.max_subscribers)
        .max_nodes(qos.max_nodes)
        .notifier_dead_event(EventId::new(EVENT_PUBLISHER_DEAD))
        .open_or_create()
        .map_err(|e| PortError::Open {
            topic: topic.to_owned(),
            detail: format!("event: {e:?}"),
        })
}

fn create_notifier(
    events: &event::PortFactory<ipc::Service>,
    topic: &str,
) -> Result<Notifier<ipc::Service>, PortError> {
    events
        .notifier_builder()
        .default_event_id(EventId::new(EVENT_DATA))
        .create()
        .map_err(|e| PortError::Create {
            topic: topic.to_owned(),
            what: "notifier",
            detail: format!("{e:?}"),
        })
}

fn create_listener(
    events: &event::PortFactory<ipc::Service>,
    topic: &str,
) -> Result<Listener<ipc::Service>, PortError> {
    events
        .listener_builder()
        .create()
        .map_err(|e| PortError::Create {
            topic: topic.to_owned(),
            what: "listener",
            detail: format!("{e:?}"),
        })
}

fn type_label<T: ?Sized>() -> String {
    core::any::type_name::<T>()
        .rsplit("::")
        .next()
        .unwrap_or("?")
        .to_owned()
}

fn check_version<M: Message>(msg: &M) -> Result<(), Refusal> {
    let got = msg.header().schema_version;
    if got != M::SCHEMA_VERSION {
        return Err(Refusal::SchemaVersion {
            got,
            expected: M::SCHEMA_VERSION,
        });
    }
    Ok(())
}

macro_rules! qos_builder {
    ($builder:expr, $qos:expr) => {
        $builder
            .max_publishers($qos.max_publishers)
            .max_subscribers($qos.max_subscribers)
            .subscriber_max_buffer_size($qos.buffer)
            .subscriber_max_borrowed_samples($qos.borrowed)
            .history_size($qos.history)
            .max_nodes($qos.max_nodes)
            .enable_safe_overflow(true)
    };
}

type FixedFactory<M> = publish_subscribe::PortFactory<ipc::Service, M, ()>;
type SliceFactory<M> =
    publish_subscribe::PortFactory<ipc::Service, [<M as SliceMessage>::Element], M>;

fn open_fixed<M: Message>(
    node: &Node<ipc::Service>,
    topic: &str,
    qos: &Qos,
) -> Result<FixedFactory<M>, PortError> {
    let b = node
        .service_builder(&service_name(topic)?)
        .publish_subscribe::<M>();
    qos_builder!(b, qos)
        .open_or_create()
        .map_err(|e| map_open_error(topic, &type_label::<M>(), e))
}

fn open_slice<M: SliceMessage>(
    node: &Node<ipc::Service>,
    topic: &str,
    qos: &Qos,
) -> Result<SliceFactory<M>, PortError> {
    let b = node
        .service_builder(&service_name(topic)?)
        .publish_subscribe::<[M::Element]>()
        .user_header::<M>();
    qos_builder!(b, qos).open_or_create().map_err(|e| {
        let label = format!("{} + [{}]", type_label::<M>(), type_label::<M::Element>());
        map_open_error(topic, &label, e)
    })
}

/// Publisher of a fixed-size message.
#[derive(Debug)]
pub struct Publisher<M: Message> {
    topic: String,
    /// This topic in the sent-topics set (0: not recorded there).
    bit: u64,
    port: IoxPublisher<ipc::Service, M, ()>,
    notifier: Notifier<ipc::Service>,
    seq: u64,
    /// Messages held by an injected delay fault, with when they are due.
    delayed: VecDeque<(Instant, M)>,
}

impl<M: Message> Publisher<M> {
    /// Opens (or creates) `topic` and a publisher on it.
    pub fn create(node: &Node<ipc::Service>, topic: &str, qos: Qos) -> Result<Self, PortError> {
        let started = Instant::now();
        let svc = open_fixed::<M>(node, topic, &qos)?;
        let port = svc
            .publisher_builder()
            .max_loaned_samples(2)
            .create()
            .map_err(|e| PortError::Create {
                topic: topic.to_owned(),
                what: "publisher",
                detail: format!("{e:?}"),
            })?;
        let notifier = create_notifier(&open_events(node, topic, &qos)?, topic)?;
        crate::startup::port_opened(topic, "publisher", started);
        Ok(Self {
            topic: topic.to_owned(),
            bit: crate::topics::topic_bit(topic),
            port,
            notifier,
            seq: 0,
            delayed: VecDeque::new(),
        })
    }

    /// Topic name.
    pub fn topic(&self) -> &str {
        &self.topic
    }

    /// Leaves this publisher's messages out of the sent-topics set ([`take_sent_topics`]): for
    /// messages that are no input of any service, such as the lock-step acknowledgements.
    pub fn unrecorded(mut self) -> Self {
        self.bit = 0;
        self
    }

    /// Sends `msg`, setting its schema version and sequence number; returns the subscribers reached.
    /// An injected fault ([`crate::faults`]) may drop, hold or corrupt it; a dropped or held message
    /// still takes its sequence number, so subscribers see the gap.
    pub fn send(&mut self, mut msg: M) -> Result<usize, SendError> {
        let h = msg.header_mut();
        h.schema_version = M::SCHEMA_VERSION;
        h.seq = self.seq;
        if !faults::armed() && self.delayed.is_empty() {
            return self.send_unvalidated(msg);
        }
        self.release_delayed()?;
        match faults::on_send(&self.topic) {
            Action::Pass => self.send_unvalidated(msg),
            Action::Drop => {
                self.seq += 1;
                Ok(0)
            }
            Action::Delay(d) => {
                self.delayed.push_back((Instant::now() + d, msg));
                self.seq += 1;
                Ok(0)
            }
            Action::Corrupt(mode, mut rng) => {
                corrupt_header(msg.header_mut(), mode, &mut rng);
                self.send_unvalidated(msg)
            }
        }
    }

    /// Sends the messages an ended or elapsed delay fault held (called on every send).
    fn release_delayed(&mut self) -> Result<(), SendError> {
        let now = Instant::now();
        while self.delayed.front().is_some_and(|(due, _)| *due <= now) {
            let (_, msg) = self.delayed.pop_front().expect("front exists");
            let seq = self.seq;
            self.send_unvalidated(msg)?;
            // The held message kept the number it was given.
            self.seq = seq;
        }
        Ok(())
    }

    /// Sends `msg` exactly as given (schema version and sequence untouched): for fault injection and
    /// tests of the receiving side.
    pub fn send_unvalidated(&mut self, msg: M) -> Result<usize, SendError> {
        let n = self.port.send_copy(msg).map_err(|e| SendError::Send {
            topic: self.topic.clone(),
            detail: format!("{e:?}"),
        })?;
        self.seq += 1;
        // A failed wake-up loses no data: the sample is queued and read on the next wake.
        count_sent(self.bit);
        let _ = self.notifier.notify();
        Ok(n)
    }
}

/// Subscriber of a fixed-size message.
#[derive(Debug)]
pub struct Subscriber<M: Message> {
    topic: String,
    port: IoxSubscriber<ipc::Service, M, ()>,
    listener: Option<Listener<ipc::Service>>,
    gaps: std::cell::RefCell<Gaps>,
}

/// The last sequence number seen from each publisher of a topic: a jump is messages this
/// subscriber never got (its queue overflowed while it was not reading, or the publisher
/// dropped them), counted for the service's profile.
#[derive(Debug, Default)]
struct Gaps {
    last: Vec<(iceoryx2::identifiers::UniquePublisherId, u64)>,
    missed: u64,
}

/// Publishers remembered per subscriber (a restarted publisher is a new one).
const GAP_PUBLISHERS: usize = 8;
/// A jump this large is a corrupted or reset sequence number, not lost messages.
const GAP_MAX: u64 = 10_000;

impl Gaps {
    fn note(&mut self, publisher: iceoryx2::identifiers::UniquePublisherId, seq: u64) {
        match self.last.iter_mut().find(|(p, _)| *p == publisher) {
            Some((_, last)) => {
                let gap = seq.saturating_sub(*last).saturating_sub(1);
                if gap < GAP_MAX {
                    self.missed += gap;
                }
                *last = seq;
            }
            None => {
                if self.last.len() >= GAP_PUBLISHERS {
                    self.last.remove(0);
                }
                self.last.push((publisher, seq));
            }
        }
    }
}

impl<M: Message> Subscriber<M> {
    /// Opens (or creates) `topic` and a subscriber on it.
    pub fn create(node: &Node<ipc::Service>, topic: &str, qos: Qos) -> Result<Self, PortError> {
        let started = Instant::now();
        let svc = open_fixed::<M>(node, topic, &qos)?;
        let port = svc
            .subscriber_builder()
            .buffer_size(qos.buffer)
            .create()
            .map_err(|e| PortError::Create {
                topic: topic.to_owned(),
                what: "subscriber",
                detail: format!("{e:?}"),
            })?;
        let listener = Some(create_listener(&open_events(node, topic, &qos)?, topic)?);
        crate::startup::port_opened(topic, "subscriber", started);
        Ok(Self {
            topic: topic.to_owned(),
            port,
            listener,
            gaps: std::cell::RefCell::new(Gaps::default()),
        })
    }

    /// Topic name.
    pub fn topic(&self) -> &str {
        &self.topic
    }

    /// The next message, if any; a message of another schema version is refused (and consumed).
    pub fn receive(&self) -> Result<Option<M>, ReceiveError> {
        let sample = self.port.receive().map_err(|e| ReceiveError::Transport {
            topic: self.topic.clone(),
            detail: format!("{e:?}"),
        })?;
        let Some(sample) = sample else {
            return Ok(None);
        };
        let msg = *sample.payload();
        self.gaps
            .borrow_mut()
            .note(sample.header().publisher_id(), msg.header().seq);
        check_version(&msg).map_err(|refusal| ReceiveError::Refused {
            topic: self.topic.clone(),
            refusal,
        })?;
        Ok(Some(msg))
    }

    /// Messages missed since the previous call (gaps in the publishers' sequence numbers).
    pub fn take_missed(&self) -> u64 {
        std::mem::take(&mut self.gaps.borrow_mut().missed)
    }

    /// The listener the publisher's notifications arrive on (attach it to a WaitSet).
    /// `None` once an executor has taken it.
    pub fn listener(&self) -> Option<&Listener<ipc::Service>> {
        self.listener.as_ref()
    }

    /// Whether a sample is queued, without consuming it.
    pub fn has_samples(&self) -> bool {
        self.port.has_samples().unwrap_or(false)
    }

    /// Takes the listener out so that a WaitSet can borrow it while the executor drives the
    /// subscriber mutably.
    pub(crate) fn take_listener(&mut self) -> Option<Listener<ipc::Service>> {
        self.listener.take()
    }
}

/// Publisher of a header + slice message (images, grids, lists).
#[derive(Debug)]
pub struct SlicePublisher<M: SliceMessage> {
    topic: String,
    /// This topic in the sent-topics set.
    bit: u64,
    port: IoxPublisher<ipc::Service, [M::Element], M>,
    notifier: Notifier<ipc::Service>,
    seq: u64,
    /// Messages held by an injected delay fault, with when they are due.
    delayed: VecDeque<(Instant, M, Vec<M::Element>)>,
}

/// A loaned shared-memory sample being filled in place; send it with [`SliceLoan::send`].
pub struct SliceLoan<'a, M: SliceMessage> {
    publisher: &'a mut SlicePublisher<M>,
    sample: SampleMutUninit<ipc::Service, [MaybeUninit<M::Element>], M>,
}

impl<M: SliceMessage> SlicePublisher<M> {
    /// Opens (or creates) `topic` and a publisher whose segment starts at `qos.initial_max_len`
    /// elements and grows by powers of two.
    pub fn create(node: &Node<ipc::Service>, topic: &str, qos: Qos) -> Result<Self, PortError> {
        let started = Instant::now();
        let svc = open_slice::<M>(node, topic, &qos)?;
        let port = svc
            .publisher_builder()
            .initial_max_slice_len(qos.initial_max_len)
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .max_loaned_samples(2)
            .create()
            .map_err(|e| PortError::Create {
                topic: topic.to_owned(),
                what: "publisher",
                detail: format!("{e:?}"),
            })?;
        let notifier = create_notifier(&open_events(node, topic, &qos)?, topic)?;
        crate::startup::port_opened(topic, "publisher", started);
        Ok(Self {
            topic: topic.to_owned(),
            bit: crate::topics::topic_bit(topic),
            port,
            notifier,
            seq: 0,
            delayed: VecDeque::new(),
        })
    }

    /// Topic name.
    pub fn topic(&self) -> &str {
        &self.topic
    }

    /// Sends the messages an ended or elapsed delay fault held (called on every send).
    fn release_delayed(&mut self) -> Result<(), SendError> {
        let now = Instant::now();
        while self.delayed.front().is_some_and(|(due, ..)| *due <= now) {
            let (_, msg, data) = self.delayed.pop_front().expect("front exists");
            let seq = self.seq;
            self.send_unvalidated(msg, &data)?;
            self.seq = seq;
        }
        Ok(())
    }

    fn stamp(&self, msg: &mut M) {
        let h = msg.header_mut();
        h.schema_version = M::SCHEMA_VERSION;
        h.seq = self.seq;
    }

    /// Loans a sample of `msg.expected_len()` elements to fill in place (the zero-copy path: the
    /// producer writes straight into shared memory).
    pub fn loan(&mut self, mut msg: M) -> Result<SliceLoan<'_, M>, SendError> {
        self.stamp(&mut msg);
        let mut sample = self
            .port
            .loan_slice_uninit(msg.expected_len())
            .map_err(|e| SendError::Loan {
                topic: self.topic.clone(),
                detail: format!("{e:?}"),
            })?;
        *sample.user_header_mut() = msg;
        Ok(SliceLoan {
            publisher: self,
            sample,
        })
    }

    /// Copies `data` into shared memory and sends it; `data` must have the promised length.
    pub fn send_slice(&mut self, msg: M, data: &[M::Element]) -> Result<usize, SendError> {
        let expected = msg.expected_len();
        if data.len() != expected {
            return Err(SendError::LengthMismatch {
                topic: self.topic.clone(),
                got: data.len(),
                expected,
            });
        }
        let mut loan = self.loan(msg)?;
        loan.write_from_slice(data);
        loan.send()
    }

    /// Sends header and payload exactly as given, with no version, sequence or length fix-up: for
    /// fault injection and tests of the receiving side.
    pub fn send_unvalidated(&mut self, msg: M, data: &[M::Element]) -> Result<usize, SendError> {
        let sample = self
            .port
            .loan_slice_uninit(data.len())
            .map_err(|e| SendError::Loan {
                topic: self.topic.clone(),
                detail: format!("{e:?}"),
            })?;
        let mut sample = sample.write_from_slice(data);
        *sample.user_header_mut() = msg;
        let n = sample.send().map_err(|e| SendError::Send {
            topic: self.topic.clone(),
            detail: format!("{e:?}"),
        })?;
        self.seq += 1;
        count_sent(self.bit);
        let _ = self.notifier.notify();
        Ok(n)
    }
}

impl<M: SliceMessage> SliceLoan<'_, M> {
    /// The header that will be sent.
    pub fn header_mut(&mut self) -> &mut M {
        self.sample.user_header_mut()
    }

    /// The uninitialised payload, for producers that write it in place.
    pub fn payload_uninit_mut(&mut self) -> &mut [MaybeUninit<M::Element>] {
        self.sample.payload_mut()
    }

    /// Writes element `i` as `f(i)` for every element.
    pub fn fill_with(&mut self, mut f: impl FnMut(usize) -> M::Element) {
        for (i, slot) in self.sample.payload_mut().iter_mut().enumerate() {
            slot.write(f(i));
        }
    }

    /// Copies `parts` one after another into the payload; together they must have the loaned
    /// length (a grid's layers, each a plain copy).
    pub fn write_parts(&mut self, parts: &[&[M::Element]]) {
        let dst = self.sample.payload_mut();
        let total: usize = parts.iter().map(|p| p.len()).sum();
        assert_eq!(dst.len(), total, "loaned length and data length differ");
        let mut at = 0;
        for part in parts {
            for (slot, v) in dst[at..at + part.len()].iter_mut().zip(part.iter()) {
                slot.write(*v);
            }
            at += part.len();
        }
    }

    /// Copies `data` (of the loaned length) into the payload.
    pub fn write_from_slice(&mut self, data: &[M::Element]) {
        self.write_parts(&[data]);
    }

    /// Sends the sample; the payload must have been written completely ([`Self::fill_with`] or
    /// [`Self::write_from_slice`]).
    pub fn send(self) -> Result<usize, SendError> {
        let SliceLoan { publisher, sample } = self;
        // SAFETY: every element type we publish is plain data (integers, floats, repr(C) structs of
        // them) and callers fill the payload before sending; an unwritten element would only carry
        // stale bytes of a previous sample, never an invalid value of these types.
        let mut sample = unsafe { sample.assume_init() };
        if faults::armed() || !publisher.delayed.is_empty() {
            publisher.release_delayed()?;
            match faults::on_send(&publisher.topic) {
                Action::Pass => {}
                Action::Drop => {
                    publisher.seq += 1;
                    return Ok(0);
                }
                Action::Delay(d) => {
                    let held = (
                        Instant::now() + d,
                        *sample.user_header(),
                        sample.payload().to_vec(),
                    );
                    publisher.delayed.push_back(held);
                    publisher.seq += 1;
                    return Ok(0);
                }
                Action::Corrupt(corrupt_mode::WRONG_SIZE, _) => {
                    // A payload one element off what the header promises.
                    let header = *sample.user_header();
                    let mut data = sample.payload().to_vec();
                    if data.pop().is_none() {
                        data.push(M::Element::default());
                    }
                    drop(sample);
                    return publisher.send_unvalidated(header, &data);
                }
                Action::Corrupt(mode, mut rng) => {
                    corrupt_header(sample.user_header_mut().header_mut(), mode, &mut rng);
                    corrupt_payload::<M::Element>(sample.payload_mut(), mode, &mut rng);
                }
            }
        }
        let n = sample.send().map_err(|e| SendError::Send {
            topic: publisher.topic.clone(),
            detail: format!("{e:?}"),
        })?;
        publisher.seq += 1;
        count_sent(publisher.bit);
        let _ = publisher.notifier.notify();
        Ok(n)
    }
}

/// A received header + slice sample, read in place from the publisher's shared memory.
pub struct SliceSample<M: SliceMessage> {
    sample: Sample<ipc::Service, [M::Element], M>,
}

impl<M: SliceMessage> SliceSample<M> {
    /// The message header.
    pub fn header(&self) -> &M {
        self.sample.user_header()
    }

    /// The payload, zero-copy.
    pub fn payload(&self) -> &[M::Element] {
        self.sample.payload()
    }
}

/// Subscriber of a header + slice message.
#[derive(Debug)]
pub struct SliceSubscriber<M: SliceMessage> {
    topic: String,
    port: IoxSubscriber<ipc::Service, [M::Element], M>,
    listener: Option<Listener<ipc::Service>>,
    gaps: std::cell::RefCell<Gaps>,
}

impl<M: SliceMessage> SliceSubscriber<M> {
    /// Opens (or creates) `topic` and a subscriber on it.
    pub fn create(node: &Node<ipc::Service>, topic: &str, qos: Qos) -> Result<Self, PortError> {
        let started = Instant::now();
        let svc = open_slice::<M>(node, topic, &qos)?;
        let port = svc
            .subscriber_builder()
            .buffer_size(qos.buffer)
            .create()
            .map_err(|e| PortError::Create {
                topic: topic.to_owned(),
                what: "subscriber",
                detail: format!("{e:?}"),
            })?;
        let listener = Some(create_listener(&open_events(node, topic, &qos)?, topic)?);
        crate::startup::port_opened(topic, "subscriber", started);
        Ok(Self {
            topic: topic.to_owned(),
            port,
            listener,
            gaps: std::cell::RefCell::new(Gaps::default()),
        })
    }

    /// Topic name.
    pub fn topic(&self) -> &str {
        &self.topic
    }

    /// The next sample, if any. A sample with another schema version, or whose slice length is
    /// not what its header promises, is refused (and released) instead of being misread.
    pub fn receive(&self) -> Result<Option<SliceSample<M>>, ReceiveError> {
        let sample = self.port.receive().map_err(|e| ReceiveError::Transport {
            topic: self.topic.clone(),
            detail: format!("{e:?}"),
        })?;
        let Some(sample) = sample else {
            return Ok(None);
        };
        let header = sample.user_header();
        self.gaps
            .borrow_mut()
            .note(sample.header().publisher_id(), header.header().seq);
        let refused = |refusal| ReceiveError::Refused {
            topic: self.topic.clone(),
            refusal,
        };
        check_version(header).map_err(refused)?;
        let (got, expected) = (sample.payload().len(), header.expected_len());
        if got != expected {
            return Err(refused(Refusal::Length { got, expected }));
        }
        Ok(Some(SliceSample { sample }))
    }

    /// Messages missed since the previous call (gaps in the publishers' sequence numbers).
    pub fn take_missed(&self) -> u64 {
        std::mem::take(&mut self.gaps.borrow_mut().missed)
    }

    /// The listener notifications arrive on; `None` once an executor has taken it.
    pub fn listener(&self) -> Option<&Listener<ipc::Service>> {
        self.listener.as_ref()
    }

    /// Whether a sample is queued, without consuming it.
    pub fn has_samples(&self) -> bool {
        self.port.has_samples().unwrap_or(false)
    }

    pub(crate) fn take_listener(&mut self) -> Option<Listener<ipc::Service>> {
        self.listener.take()
    }
}

/// Corrupts a message header for an injected fault: a wrong schema version, or one flipped bit in
/// its sequence number, flags or stamp (a flipped stamp bit makes the data look stale or from the
/// future, which receivers must notice).
fn corrupt_header(h: &mut MsgHeader, mode: u32, rng: &mut Rng) {
    match mode {
        corrupt_mode::WRONG_VERSION => h.schema_version = h.schema_version.wrapping_add(1),
        corrupt_mode::BIT_FLIP => match rng.below(3) {
            0 => h.seq ^= 1 << rng.below(64),
            1 => h.flags ^= 1 << rng.below(32),
            _ => h.stamp_ns ^= 1 << rng.below(64),
        },
        _ => {}
    }
}

/// Corrupts a payload in place: bit flips or NaNs where the element is a primitive number (every
/// bit pattern of those is a valid value); structured elements keep their bytes and the fault
/// hits the header only.
fn corrupt_payload<E: 'static>(data: &mut [E], mode: u32, rng: &mut Rng) {
    let id = TypeId::of::<E>();
    if mode == corrupt_mode::NAN && id == TypeId::of::<f32>() {
        // SAFETY: E is f32 (checked above), so the slice is a slice of f32.
        let floats =
            unsafe { core::slice::from_raw_parts_mut(data.as_mut_ptr().cast::<f32>(), data.len()) };
        faults::poison_floats(floats, rng);
        return;
    }
    let numeric = [
        TypeId::of::<u8>(),
        TypeId::of::<i8>(),
        TypeId::of::<u16>(),
        TypeId::of::<i16>(),
        TypeId::of::<u32>(),
        TypeId::of::<i32>(),
        TypeId::of::<u64>(),
        TypeId::of::<f32>(),
        TypeId::of::<f64>(),
    ];
    if matches!(mode, corrupt_mode::BIT_FLIP | corrupt_mode::NAN) && numeric.contains(&id) {
        // SAFETY: E is a primitive number: no padding, and every bit pattern is a valid value.
        let bytes = unsafe {
            core::slice::from_raw_parts_mut(
                data.as_mut_ptr().cast::<u8>(),
                core::mem::size_of_val(data),
            )
        };
        faults::flip_bits(bytes, rng);
    }
}
