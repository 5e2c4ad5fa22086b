//! Frames between threads of one process: the serial runner's transport, so a job run in
//! one process passes its transitions through the same encoding, validation and replay
//! service as a distributed one. Unbounded, like the other transports' queues it never
//! drops a frame; a sender whose receiver is gone gets [`TransportError::NoReceiver`].

use std::sync::mpsc;
use std::time::Duration;

use super::{FrameReceiver, FrameSender, TransportError};

const NAME: &str = "in-process";

/// A connected sender and receiver.
pub fn channel() -> (InProcessSender, InProcessReceiver) {
    let (tx, rx) = mpsc::channel();
    (InProcessSender { tx }, InProcessReceiver { rx })
}

#[derive(Clone)]
pub struct InProcessSender {
    tx: mpsc::Sender<Vec<u8>>,
}

pub struct InProcessReceiver {
    rx: mpsc::Receiver<Vec<u8>>,
}

impl FrameSender for InProcessSender {
    fn send(&mut self, frame: &[u8]) -> Result<(), TransportError> {
        self.tx.send(frame.to_vec()).map_err(|_| TransportError::NoReceiver { transport: NAME, waited_ms: 0 })
    }
}

impl FrameReceiver for InProcessReceiver {
    fn receive(&mut self, timeout: Duration, on_frame: &mut dyn FnMut(&[u8])) -> Result<usize, TransportError> {
        let first = match self.rx.recv_timeout(timeout) {
            Ok(frame) => frame,
            // Every sender gone reads as a quiet transport: the receiver's owner decides
            // when a job is over.
            Err(mpsc::RecvTimeoutError::Timeout | mpsc::RecvTimeoutError::Disconnected) => return Ok(0),
        };
        on_frame(&first);
        let mut n = 1;
        while let Ok(frame) = self.rx.try_recv() {
            on_frame(&frame);
            n += 1;
        }
        Ok(n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_arrive_in_order_and_a_lone_sender_is_told_so() {
        let (mut tx, mut rx) = channel();
        for f in [&b"a"[..], b"bc", b"def"] {
            tx.send(f).expect("receiver is there");
        }
        let mut got = Vec::new();
        assert_eq!(rx.receive(Duration::ZERO, &mut |f| got.push(f.to_vec())).expect("receives"), 3);
        assert_eq!(got, [b"a".to_vec(), b"bc".to_vec(), b"def".to_vec()]);
        assert_eq!(rx.receive(Duration::from_millis(5), &mut |_| {}).expect("times out"), 0);
        drop(rx);
        assert!(matches!(tx.send(b"x"), Err(TransportError::NoReceiver { .. })));
    }
}
