//! The sequence acceptance window of a link (PROTOCOL.md): a frame is accepted when its sequence
//! number is newer than the last accepted one by at most [`WINDOW`]. One frame outside the window
//! (a replay, or a forged or corrupted jump ahead, up to 2^64 - 1) is counted and never moves
//! it, so no single frame can make the board's real frames read as stale. A board that
//! restarts its counter sends [`RESYNC_FRAMES`] consecutive numbers outside the window, and the
//! window moves to them.

/// How far ahead of the last accepted frame a sequence number may be (frames): 2 s of frames
/// at 500 Hz, longer than any gap the supervisor rides out (`max_lost_frames` <= 50).
pub const WINDOW: u64 = 1000;

/// Consecutive sequence numbers outside the window that re-anchor it (a board's restart): fewer
/// than the lost frames that stop the robot.
pub const RESYNC_FRAMES: u32 = 5;

/// What the window made of one sequence number.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// Newer than the last by at most [`WINDOW`], or the first: accepted.
    Accepted,
    /// Outside the window: not newer than the last accepted, or too far ahead. Rejected.
    OutOfWindow,
    /// The last of [`RESYNC_FRAMES`] consecutive numbers outside the window: the window moved
    /// to it, and it is accepted.
    Resynchronised,
}

/// One sender's window.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SequenceWindow {
    last: Option<u64>,
    /// The run of consecutive numbers outside the window: its last number and its length.
    run: Option<(u64, u32)>,
}

impl SequenceWindow {
    /// Judge `seq` and move the window when it is accepted.
    pub fn judge(&mut self, seq: u64) -> Verdict {
        let Some(last) = self.last else {
            self.last = Some(seq);
            return Verdict::Accepted;
        };
        if seq > last && seq - last <= WINDOW {
            self.last = Some(seq);
            self.run = None;
            return Verdict::Accepted;
        }
        let run = match self.run {
            Some((previous, n)) if previous.checked_add(1) == Some(seq) => n + 1,
            _ => 1,
        };
        if run >= RESYNC_FRAMES {
            self.last = Some(seq);
            self.run = None;
            Verdict::Resynchronised
        } else {
            self.run = Some((seq, run));
            Verdict::OutOfWindow
        }
    }

    /// The last accepted sequence number.
    pub fn last(&self) -> Option<u64> {
        self.last
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn judged(w: &mut SequenceWindow, seqs: impl IntoIterator<Item = u64>) -> Vec<Verdict> {
        seqs.into_iter().map(|s| w.judge(s)).collect()
    }

    #[test]
    fn one_forged_frame_at_the_end_of_the_counter_neither_passes_nor_blinds() {
        let mut w = SequenceWindow::default();
        assert!(judged(&mut w, 1..=10).iter().all(|v| *v == Verdict::Accepted));
        assert_eq!(w.judge(u64::MAX), Verdict::OutOfWindow);
        assert_eq!(w.judge(WINDOW + 11), Verdict::OutOfWindow, "past the window");
        assert!(judged(&mut w, 11..=20).iter().all(|v| *v == Verdict::Accepted), "the board goes on");
        assert_eq!(w.last(), Some(20));
    }

    #[test]
    fn replays_are_rejected_and_gaps_within_the_window_accepted() {
        let mut w = SequenceWindow::default();
        assert_eq!(
            judged(&mut w, [5, 5, 4, 6]),
            [Verdict::Accepted, Verdict::OutOfWindow, Verdict::OutOfWindow, Verdict::Accepted]
        );
        assert_eq!(w.judge(6 + WINDOW), Verdict::Accepted, "a gap of WINDOW lost frames");
    }

    #[test]
    fn a_restarted_board_resynchronises_after_its_fifth_frame() {
        let mut w = SequenceWindow::default();
        judged(&mut w, 1000..=2000);
        let after: Vec<Verdict> = judged(&mut w, 0..7);
        let expected = [
            Verdict::OutOfWindow,
            Verdict::OutOfWindow,
            Verdict::OutOfWindow,
            Verdict::OutOfWindow,
            Verdict::Resynchronised,
            Verdict::Accepted,
            Verdict::Accepted,
        ];
        assert_eq!(after, expected);
        // A run broken by a real frame starts again.
        let mut w = SequenceWindow::default();
        judged(&mut w, 1..=10);
        assert!(judged(&mut w, [500_000, 500_001, 11, 500_002, 500_003, 500_004])
            .iter()
            .all(|v| *v != Verdict::Resynchronised));
    }

    proptest! {
        #[test]
        fn frames_outside_the_window_never_move_it_alone(
            start in 0u64..u64::MAX / 2,
            forged in proptest::collection::vec(any::<u64>(), 0..(RESYNC_FRAMES as usize)),
        ) {
            let mut w = SequenceWindow::default();
            w.judge(start);
            for f in &forged {
                if *f <= start || *f - start > WINDOW {
                    // Fewer than RESYNC_FRAMES frames: none can re-anchor the window.
                    prop_assert_eq!(w.judge(*f), Verdict::OutOfWindow);
                }
            }
            prop_assert_eq!(w.last(), Some(start));
            prop_assert_eq!(w.judge(start + 1), Verdict::Accepted);
        }
    }
}
