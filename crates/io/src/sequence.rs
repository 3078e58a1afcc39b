//! The session and sequence acceptance window of one sender (PROTOCOL.md v3). Every frame names
//! its sender's session epoch, new at each start of the sender, and its sequence number in that
//! session. Within the current session a frame is accepted when its number is newer than the
//! last accepted one by at most [`WINDOW`]; one not newer (a replay) or further ahead (a forged
//! or corrupted jump, up to 2^64 - 1) is refused and never moves the window, so no frame can
//! make the sender's real frames read as stale. A restarted sender's frames name a new epoch:
//! [`RESYNC_FRAMES`] consecutive ones of it (one epoch, consecutive numbers) open its session.

/// How far ahead of the last accepted frame a sequence number may be (frames): 2 s of frames
/// at 500 Hz, longer than any gap the supervisor rides out (`max_lost_frames` <= 50).
pub const WINDOW: u64 = 1000;

/// Consecutive frames of a new session that open it (a sender's restart): 10 ms at 500 Hz,
/// fewer than the lost frames that stop the robot.
pub const RESYNC_FRAMES: u32 = 5;

/// What the window made of one frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// Of the current session and newer than the last by at most [`WINDOW`], or the first
    /// frame heard: accepted.
    Accepted,
    /// Of the current session and not newer than the last accepted: refused.
    Replayed,
    /// Of the current session and more than [`WINDOW`] ahead: refused.
    Ahead,
    /// Of another session, not (yet) [`RESYNC_FRAMES`] consecutive frames of it: refused.
    OtherSession,
    /// The last of [`RESYNC_FRAMES`] consecutive frames of a new session: the window moved to
    /// it, and it is accepted.
    Resynchronised,
}

impl Verdict {
    pub fn accepted(self) -> bool {
        matches!(self, Verdict::Accepted | Verdict::Resynchronised)
    }
}

/// One sender's window.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SessionWindow {
    /// The current session and its last accepted sequence number.
    last: Option<(u32, u64)>,
    /// The run of consecutive frames of another session: its epoch, last number and length.
    run: Option<(u32, u64, u32)>,
}

impl SessionWindow {
    /// Judge a frame of session `epoch` numbered `seq`, and move the window when it is accepted.
    pub fn judge(&mut self, epoch: u32, seq: u64) -> Verdict {
        let Some((current, last)) = self.last else {
            self.last = Some((epoch, seq));
            return Verdict::Accepted;
        };
        if epoch == current {
            return if seq <= last {
                Verdict::Replayed
            } else if seq - last > WINDOW {
                Verdict::Ahead
            } else {
                self.last = Some((epoch, seq));
                self.run = None;
                Verdict::Accepted
            };
        }
        let run = match self.run {
            Some((e, previous, n)) if e == epoch && previous.checked_add(1) == Some(seq) => n + 1,
            _ => 1,
        };
        if run >= RESYNC_FRAMES {
            self.last = Some((epoch, seq));
            self.run = None;
            Verdict::Resynchronised
        } else {
            self.run = Some((epoch, seq, run));
            Verdict::OtherSession
        }
    }

    /// The current session and its last accepted sequence number.
    pub fn last(&self) -> Option<(u32, u64)> {
        self.last
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn judged(w: &mut SessionWindow, epoch: u32, seqs: impl IntoIterator<Item = u64>) -> Vec<Verdict> {
        seqs.into_iter().map(|s| w.judge(epoch, s)).collect()
    }

    #[test]
    fn one_forged_frame_at_the_end_of_the_counter_neither_passes_nor_blinds() {
        let mut w = SessionWindow::default();
        assert!(judged(&mut w, 7, 1..=10).iter().all(|v| *v == Verdict::Accepted));
        assert_eq!(w.judge(7, u64::MAX), Verdict::Ahead);
        assert_eq!(w.judge(7, WINDOW + 11), Verdict::Ahead, "past the window");
        assert!(judged(&mut w, 7, 11..=20).iter().all(|v| *v == Verdict::Accepted), "the board goes on");
        assert_eq!(w.last(), Some((7, 20)));
    }

    #[test]
    fn jumps_ahead_never_move_the_window_however_many() {
        let mut w = SessionWindow::default();
        judged(&mut w, 7, 1..=10);
        assert!(judged(&mut w, 7, 5000..5100).iter().all(|v| *v == Verdict::Ahead));
        assert_eq!(w.judge(7, 11), Verdict::Accepted);
    }

    #[test]
    fn replays_are_refused_and_gaps_within_the_window_accepted() {
        let mut w = SessionWindow::default();
        assert_eq!(
            judged(&mut w, 1, [5, 5, 4, 6]),
            [Verdict::Accepted, Verdict::Replayed, Verdict::Replayed, Verdict::Accepted]
        );
        assert_eq!(w.judge(1, 6 + WINDOW), Verdict::Accepted, "a gap of WINDOW lost frames");
    }

    #[test]
    fn a_restarted_board_resynchronises_on_its_fifth_consecutive_frame_of_the_new_session() {
        let mut w = SessionWindow::default();
        judged(&mut w, 1, 1000..=2000);
        let after = judged(&mut w, 2, 1..=7);
        let expected = [
            Verdict::OtherSession,
            Verdict::OtherSession,
            Verdict::OtherSession,
            Verdict::OtherSession,
            Verdict::Resynchronised,
            Verdict::Accepted,
            Verdict::Accepted,
        ];
        assert_eq!(after, expected);
        assert_eq!(w.judge(1, 2001), Verdict::OtherSession, "the old session is over");
        // A run broken by a frame of another session, or by a gap in the numbers, starts again.
        let mut w = SessionWindow::default();
        judged(&mut w, 1, 1..=10);
        let broken = [(2, 1), (2, 2), (3, 3), (2, 3), (2, 4), (2, 6), (2, 7)];
        assert!(broken.iter().all(|(e, s)| w.judge(*e, *s) == Verdict::OtherSession));
        assert_eq!(w.judge(1, 11), Verdict::Accepted, "the real session goes on meanwhile");
    }

    proptest! {
        #[test]
        fn fewer_than_resync_frames_never_move_the_window(
            start in 0u64..u64::MAX / 2,
            forged in proptest::collection::vec((0u32..4, any::<u64>()), 0..(RESYNC_FRAMES as usize)),
        ) {
            let mut w = SessionWindow::default();
            w.judge(0, start);
            for (epoch, seq) in &forged {
                let fresh = *epoch == 0 && *seq > start && *seq - start <= WINDOW;
                if !fresh {
                    prop_assert!(!w.judge(*epoch, *seq).accepted());
                }
            }
            prop_assert_eq!(w.last().map(|(e, _)| e), Some(0));
            prop_assert!(w.judge(0, w.last().map_or(0, |(_, s)| s) + 1).accepted());
        }
    }
}
