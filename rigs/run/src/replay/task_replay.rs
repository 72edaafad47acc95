//! One task's recorded steps re-executed, life by life, the same way for
//! every task slot ([`ReplayedTask`]): its inbound links are the topology's,
//! in a fresh `System` per life (the task as the run built it, its links'
//! value faults without their timing); each step waits until every sample
//! it consumed has been replayed, then gets exactly those, at its own tick.
//! The recorded steps come a window of the recording at a time
//! ([`Replaying::window`]) and are dropped once replayed.

use std::collections::VecDeque;

use hil_core::msg::{HasHeader, Header};
use hil_core::schedule::Arrival;
use hil_core::system::Message;
use hil_core::topology::{LinkSpec, Stage, TaskId, Topic, Topology};

use super::error::{bad, BadRecording, Halt};
use super::published::{Found, Published};
use super::recorded::{in_send_order, messages, topic_name, Lives};
use super::tasks::{ConsumedField, ReplayedTask};
use crate::inprocess::{Numbering, RunSystem};
use crate::spec::RunSpec;
use crate::trace::RunTrace;

/// What every task's replay shares.
pub(super) struct Run {
    /// The run's spec with its links untimed ([`hil_core::link::Links::untimed`]).
    pub spec: RunSpec,
    pub session: u64,
    pub topology: Topology,
}

/// What the replay loop asks of each task (object-safe: the loop holds
/// every slot's side by side).
pub(super) trait Replaying {
    /// Takes this task's recorded steps (and samples) of the next window
    /// of the recording.
    fn window(
        &mut self,
        run: &Run,
        rec: &RunTrace,
        not_exact: &mut Vec<String>,
    ) -> Result<(), Halt>;
    /// Runs every step whose inputs have been replayed; false: none could.
    fn advance(&mut self, run: &Run, out: &mut Published) -> Result<bool, Halt>;
    /// Recorded steps not replayed (their inputs are not in the recording).
    fn left(&self) -> usize;
    /// The oldest sample of `t` one of its links still holds.
    fn holds(&self, t: Topic) -> Option<usize>;
    /// Checks once the whole recording has been given.
    fn finish(&self) -> Result<(), BadRecording>;
}

/// The replay of task slot `task`: `None` for an external process, whose
/// recorded outputs go into the replay as they were (an opaque task,
/// [`feed_back`]).
pub(super) fn replaying<R: ReplayedTask + 'static>(
    task: R,
    run: &Run,
) -> Result<Option<Box<dyn Replaying>>, BadRecording> {
    if R::opaque(&run.spec) {
        return Ok(None);
    }
    Ok(Some(Box::new(TaskReplay::new(task, run)?)))
}

/// An opaque task's recorded outputs in `rec` (a window), unchanged. Those
/// a link consumes must each be named uniquely by their header's (seq,
/// tick), which is how the consumers' map names them.
pub(super) fn feed_back(
    task: TaskId,
    run: &Run,
    rec: &RunTrace,
    out: &mut Published,
) -> Result<(), BadRecording> {
    let produced = Topic::ALL
        .into_iter()
        .filter(|t| t.producer().task() == task);
    for t in produced {
        if !run.topology.links.iter().any(|l| l.topic == t) {
            // Nothing reads it: as recorded, in the recording's order.
            rec.messages()
                .filter(|m| m.topic() == t)
                .for_each(|m| _ = out.push(m));
            continue;
        }
        for m in messages(rec, t) {
            if !out.push(m) {
                let h = m.header();
                return Err(bad(format!(
                    "{}: two messages of the external process carry seq {} and tick {}: header.seq must be its own count of messages on the topic (docs/bus.md), else the consumption map cannot tell them apart; the run cannot be replayed",
                    topic_name(t),
                    h.seq,
                    h.tick
                )));
            }
        }
    }
    Ok(())
}

/// One inbound link of the task and what it delivered at the last step.
struct InLink<S> {
    spec: LinkSpec,
    consumed: ConsumedField<S>,
    /// The producer sample the previous step used (its index in `Published`).
    held: Option<usize>,
}

/// Messages of one topic as the windows give them, in send order.
#[derive(Default)]
struct Arriving {
    lives: Lives,
    /// The (sent_ns, seq) of the last one: the next window's must be later.
    last: Option<(u64, u32)>,
    /// Messages taken so far.
    total: usize,
}

impl Arriving {
    /// Takes the window's messages `v` (in send order); `Ok(restarts)`: the
    /// positions (among all taken) where a new life begins.
    fn take<T>(
        &mut self,
        t: Topic,
        v: &[T],
        header: impl Fn(&T) -> &Header,
    ) -> Result<Vec<usize>, Halt> {
        let key = |h: &Header| (h.sent_ns, h.seq);
        if let (Some(last), Some(first)) = (self.last, v.first()) {
            if key(header(first)) < last {
                return Err(Halt::Whole(format!(
                    "{}: a message sent before the previous window's last",
                    topic_name(t)
                )));
            }
        }
        let mut restarts = Vec::new();
        for m in v {
            if self.lives.next(t, header(m).seq)? {
                restarts.push(self.total);
            }
            self.total += 1;
        }
        if let Some(m) = v.last() {
            self.last = Some(key(header(m)));
        }
        Ok(restarts)
    }
}

struct TaskReplay<R: ReplayedTask> {
    task: R,
    /// Its recorded steps not yet replayed, in send order (the front is
    /// the next one), and where a restarted life begins (step indices).
    steps: VecDeque<R::Step>,
    arriving: Arriving,
    life_starts: VecDeque<usize>,
    /// For a task with a `Stage::Sample`: that topic, the stamps of its
    /// recorded samples not yet taken (sample i is taken right before
    /// step i), and how many were recorded.
    sampled_topic: Option<Topic>,
    sample_stamps: VecDeque<u64>,
    samples: Arriving,
    sampled: usize,
    /// This life's process: the task and its inbound links.
    system: RunSystem,
    numbering: Numbering,
    inbound: Vec<InLink<R::Step>>,
    replayed: usize,
    /// A step of the recording had a stamp (a realtime run).
    stamped: bool,
}

impl<R: ReplayedTask> TaskReplay<R> {
    fn new(task: R, run: &Run) -> Result<Self, BadRecording> {
        let name = R::TASK.name();
        let mut inbound = Vec::new();
        for l in run.topology.links.iter().filter(|l| l.to == R::TASK) {
            let Some(consumed) = R::consumed(l.id) else {
                return Err(bad(format!(
                    "{}: the {name} records no sample it used on link {} (docs/bus.md): it cannot be replayed",
                    topic_name(R::STEPS),
                    link_name(l)
                )));
            };
            inbound.push(InLink {
                spec: *l,
                consumed,
                held: None,
            });
        }
        Ok(TaskReplay {
            system: life_system(run, R::TASK)?,
            task,
            steps: VecDeque::new(),
            arriving: Arriving::default(),
            life_starts: VecDeque::new(),
            sampled_topic: Topic::ALL
                .into_iter()
                .find(|t| t.producer() == Stage::Sample(R::TASK)),
            sample_stamps: VecDeque::new(),
            samples: Arriving::default(),
            sampled: 0,
            numbering: Numbering::default(),
            inbound,
            replayed: 0,
            stamped: false,
        })
    }

    /// A restarted process: a fresh task and fresh inbound links.
    fn start_life(&mut self, run: &Run) -> Result<(), BadRecording> {
        self.system = life_system(run, R::TASK)?;
        self.numbering = Numbering::default();
        for l in &mut self.inbound {
            l.held = None;
        }
        Ok(())
    }

    fn publish(numbering: &mut Numbering, out: &mut Published, mut msg: Message) {
        numbering.number(&mut msg);
        out.push(msg);
    }

    /// The producer sample each inbound link delivered to `step` (`None`:
    /// none yet); `Ok(None)`: one is not replayed yet.
    fn consumed_samples(
        &self,
        step: &R::Step,
        out: &Published,
    ) -> Result<Option<Vec<Option<usize>>>, Halt> {
        let mut v = Vec::with_capacity(self.inbound.len());
        for l in &self.inbound {
            let Some(key) = (l.consumed)(step).key() else {
                v.push(None);
                continue;
            };
            match out.find(l.spec.topic, key) {
                Found::At(i) => v.push(Some(i)),
                Found::NotYet => return Ok(None),
                Found::Dropped => {
                    return Err(Halt::Whole(format!(
                        "{}: a step used a sample older than those held",
                        link_name(&l.spec)
                    )))
                }
            }
        }
        Ok(Some(v))
    }

    /// The notes a realtime recording of this task gets.
    fn stamped_notes(
        run: &Run,
        inbound: &[InLink<R::Step>],
        not_exact: &mut Vec<String>,
    ) -> Result<(), BadRecording> {
        for l in inbound {
            let Some(section) = l.spec.faults else {
                continue;
            };
            let faults = l.spec.faults_in(&run.spec.links).map_err(bad)?;
            if faults.stuck_from_s.is_some() && !R::STEPS_AT_WALL_TICK {
                not_exact.push(format!(
                    "[links.{section}] stuck_from_s: the receiver's wall tick is not recorded, the freeze is replayed at its step tick"
                ));
            }
        }
        Ok(())
    }
}

impl<R: ReplayedTask> Replaying for TaskReplay<R> {
    fn window(
        &mut self,
        run: &Run,
        rec: &RunTrace,
        not_exact: &mut Vec<String>,
    ) -> Result<(), Halt> {
        self.task.window(rec);
        let steps = in_send_order(R::recorded(rec), |s| s.header());
        let name = R::TASK.name();
        for start in self.arriving.take(R::STEPS, &steps, |s| s.header())? {
            if !R::RESTARTS {
                return Err(bad(format!(
                    "{}: the {name} restarted; a {name} cannot be replayed across a restart",
                    topic_name(R::STEPS)
                ))
                .into());
            }
            self.life_starts.push_back(start);
        }
        if !self.stamped && steps.iter().any(|s| s.header().sent_ns > 0) {
            self.stamped = true;
            Self::stamped_notes(run, &self.inbound, not_exact)?;
        }
        self.steps.extend(steps);
        if let Some(t) = self.sampled_topic {
            let samples = messages(rec, t);
            self.samples.take(t, &samples, Message::header)?;
            self.sample_stamps
                .extend(samples.iter().map(|m| m.header().sent_ns));
        }
        Ok(())
    }

    fn advance(&mut self, run: &Run, out: &mut Published) -> Result<bool, Halt> {
        let mut progress = false;
        while let Some(&recorded) = self.steps.front() {
            if self.life_starts.front() == Some(&self.replayed) {
                self.life_starts.pop_front();
                self.start_life(run)?;
            }
            // The sample comes before the step's inputs (a consumer of it
            // may be what the step waits for).
            if self.sampled_topic.is_some() && self.sampled == self.replayed {
                let Some(stamp) = self.sample_stamps.pop_front() else {
                    break;
                };
                if let Some(s) = R::sample(&mut self.system, stamp) {
                    Self::publish(&mut self.numbering, out, s);
                }
                self.sampled += 1;
                progress = true;
            }
            let Some(samples) = self.consumed_samples(&recorded, out)? else {
                break;
            };
            let k = R::tick(&self.system, &recorded);
            // Each sample the step used reaches its link at the step's own
            // tick: the recording says it had arrived by then.
            let arrival = Arrival::Drained { wall_tick: k };
            for (l, sample) in self.inbound.iter_mut().zip(&samples) {
                let Some(i) = *sample else { continue };
                match l.held {
                    Some(h) if h == i => continue,
                    Some(h) if i < h => {
                        return Err(bad(format!(
                            "{}: a step used producer sample #{i} after #{h}: the consumption map is not in send order",
                            link_name(&l.spec)
                        ))
                        .into())
                    }
                    _ => {}
                }
                self.system.accept(arrival, out.get(l.spec.topic, i));
                l.held = Some(i);
            }
            let (numbering, system) = (&mut self.numbering, &mut self.system);
            let stepped = self.task.step(system, k, &recorded, &mut |m| {
                Self::publish(numbering, out, m)
            });
            let Some(step) = stepped else { break };
            // The step consumed what the recorded one did, else its links
            // are not the run's (one drops what the run's delivered).
            for l in &self.inbound {
                let (got, want) = ((l.consumed)(&step), (l.consumed)(&recorded));
                if got != want {
                    return Err(bad(format!(
                        "{}: the replayed step at tick {k} used {} where the recorded one used {}: the link's faults ([links]) differ from the run's, or the recording is not of this run",
                        link_name(&l.spec),
                        sample_name(got),
                        sample_name(want)
                    ))
                    .into());
                }
            }
            Self::publish(&mut self.numbering, out, R::message(step));
            self.steps.pop_front();
            self.replayed += 1;
            progress = true;
        }
        Ok(progress)
    }

    fn left(&self) -> usize {
        self.steps.len()
    }

    fn holds(&self, t: Topic) -> Option<usize> {
        self.inbound
            .iter()
            .filter(|l| l.spec.topic == t)
            .filter_map(|l| l.held)
            .min()
    }

    fn finish(&self) -> Result<(), BadRecording> {
        match self.sampled_topic {
            Some(t) if self.samples.total < self.arriving.total => Err(bad(format!(
                "{}: {} samples for {} {} steps: the recording lost samples",
                topic_name(t),
                self.samples.total,
                self.arriving.total,
                R::TASK.name()
            ))),
            _ => Ok(()),
        }
    }
}

/// A link as the user names it: its `[links.*]` section, else its id.
fn link_name(l: &LinkSpec) -> String {
    l.faults
        .map_or_else(|| format!("{:?}", l.id), |f| format!("links.{f}"))
}

fn sample_name(c: hil_core::msg::Consumed) -> String {
    c.key().map_or("no sample".into(), |(seq, tick)| {
        format!("sample seq {seq} tick {tick}")
    })
}

/// A process running only `task`, as the run built it, with fresh inbound links.
fn life_system(run: &Run, task: TaskId) -> Result<RunSystem, BadRecording> {
    crate::inprocess::process_system(&run.spec, run.session, run.topology, task)
        .map_err(|e| bad(format!("{e:#}")))
}
