//! Moving batches over the zenoh session, counted: adding an item to the
//! outgoing batch, sending it, and receiving one whole (dropped whole and
//! counted when it is of another session or ABI version, or damaged).

use std::time::Duration;

use zenoh::Wait as _;

use crate::stats::Counters;
use crate::wire::{self, BatchWriter, Item};
use crate::{zerr, RemoteError};

/// Adds an item to the batch, counted as sent.
pub(crate) fn push(batch: &mut BatchWriter, item: Item, counters: &Counters) {
    counters.sent(&item);
    batch.push(&item);
}

/// Sends a batch.
pub(crate) fn send(
    publisher: &zenoh::pubsub::Publisher<'_>,
    batch: &BatchWriter,
    counters: &Counters,
) -> Result<(), RemoteError> {
    publisher.put(batch.bytes()).wait().map_err(zerr)?;
    counters.batch_sent();
    Ok(())
}

/// The items of the next batch of this session within `timeout` (`None`:
/// nothing came, or the batch was refused and counted).
pub(crate) fn receive(
    sub: &zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
    session: u64,
    timeout: Duration,
    counters: &Counters,
) -> Result<Option<Vec<Item>>, RemoteError> {
    let Some(sample) = sub.recv_timeout(timeout).map_err(zerr)? else {
        return Ok(None);
    };
    counters.batch_received();
    let bytes = sample.payload().to_bytes();
    let mut items = Vec::new();
    match wire::decode(&bytes, session, |i| items.push(i)) {
        Ok(_) => Ok(Some(items)),
        Err(r) => {
            counters.refused(r.to_string());
            Ok(None)
        }
    }
}
