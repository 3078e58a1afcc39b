//! Command authority, at the edge (the services thread, never the control loop): the operator
//! lock. Motion commands (station target, balance, stop, reset, end-effector target) come only
//! from the client holding the lock; with nobody holding it they are refused, so that no
//! process moves the robot without first taking control by name. Any client may always
//! e-stop. The lock is tied to the holder's iceoryx2 client port: it is released when that
//! port is gone (the client dropped it, or its process died and the bridge cleaned it up).

use ballbot_io::services::{ClientName, ClientNameError};

/// What a request asks of the lock.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Action {
    /// An e-stop: open to every client.
    EStop,
    /// A command that moves the robot or changes its mode.
    Motion,
    Lock,
    Unlock,
}

/// Why a request was refused for authority.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum AuthorityError {
    #[error("refused: {0}")]
    BadName(#[from] ClientNameError),
    #[error("refused: motion commands need the operator lock and nobody holds it (send lock first)")]
    NotLocked,
    #[error("refused: the operator lock is held by {0}")]
    HeldBy(ClientName),
    #[error("unlock refused: nobody holds the operator lock")]
    UnlockFree,
    #[error("unlock refused: the operator lock is held by {0}")]
    UnlockHeldBy(ClientName),
}

/// What an accepted request did to the lock.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Granted {
    /// Nothing: the request goes on to the loop.
    Pass,
    Taken,
    /// Taken again by its holder.
    Kept,
    Given,
}

/// The operator lock over client identities `Id` (iceoryx2's `UniqueClientId` in the daemon).
#[derive(Debug, Default)]
pub struct Authority<Id> {
    holder: Option<(Id, ClientName)>,
}

impl<Id: Copy + Eq> Authority<Id> {
    pub fn new() -> Authority<Id> {
        Authority { holder: None }
    }

    /// Judge `action` from the client `id` named `name` (unchecked bytes of the request). An
    /// e-stop passes even without a valid name: like the button, it is never refused.
    pub fn judge(&mut self, id: Id, name: &[u8; 32], action: Action) -> Result<Granted, AuthorityError> {
        if action == Action::EStop {
            return Ok(Granted::Pass);
        }
        let name = ClientName::from_bytes(name)?;
        let mine = self.holder.is_some_and(|h| h.0 == id);
        match (action, self.holder) {
            (Action::EStop, _) => Ok(Granted::Pass),
            (Action::Motion, Some(_)) if mine => Ok(Granted::Pass),
            (Action::Motion, Some(h)) => Err(AuthorityError::HeldBy(h.1)),
            (Action::Motion, None) => Err(AuthorityError::NotLocked),
            (Action::Lock, Some(_)) if mine => Ok(Granted::Kept),
            (Action::Lock, Some(h)) => Err(AuthorityError::HeldBy(h.1)),
            (Action::Lock, None) => {
                self.holder = Some((id, name));
                Ok(Granted::Taken)
            }
            (Action::Unlock, Some(_)) if mine => {
                self.holder = None;
                Ok(Granted::Given)
            }
            (Action::Unlock, Some(h)) => Err(AuthorityError::UnlockHeldBy(h.1)),
            (Action::Unlock, None) => Err(AuthorityError::UnlockFree),
        }
    }

    /// Release the lock if its holder is no longer among the `alive` clients; the holder's
    /// name if it was released.
    pub fn release_unless(&mut self, alive: impl Fn(Id) -> bool) -> Option<ClientName> {
        let (id, name) = self.holder?;
        if alive(id) {
            return None;
        }
        self.holder = None;
        Some(name)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn name(s: &str) -> [u8; 32] {
        ClientName::new(s).map(|n| n.bytes()).unwrap_or_else(|e| panic!("{e}"))
    }

    #[test]
    fn only_the_holder_commands_motion_and_anyone_e_stops() {
        let (a, b) = (name("a"), name("b"));
        let mut auth = Authority::new();
        assert_eq!(auth.judge(1, &a, Action::Motion), Err(AuthorityError::NotLocked));
        assert_eq!(auth.judge(2, &b, Action::EStop), Ok(Granted::Pass));
        assert_eq!(auth.judge(1, &a, Action::Lock), Ok(Granted::Taken));
        assert_eq!(auth.judge(1, &a, Action::Lock), Ok(Granted::Kept));
        assert_eq!(auth.judge(1, &a, Action::Motion), Ok(Granted::Pass));
        let held = auth.judge(2, &b, Action::Motion);
        assert_eq!(held.map_err(|e| e.to_string()), Err("refused: the operator lock is held by a".to_owned()));
        assert!(matches!(auth.judge(2, &b, Action::Lock), Err(AuthorityError::HeldBy(h)) if h.as_str() == "a"));
        assert!(matches!(auth.judge(2, &b, Action::Unlock), Err(AuthorityError::UnlockHeldBy(h)) if h.as_str() == "a"));
        // The same name from another port is another client.
        assert!(matches!(auth.judge(3, &a, Action::Motion), Err(AuthorityError::HeldBy(_))));
        assert_eq!(auth.judge(2, &b, Action::EStop), Ok(Granted::Pass));
        assert_eq!(auth.judge(1, &a, Action::Unlock), Ok(Granted::Given));
        assert_eq!(auth.judge(1, &a, Action::Unlock), Err(AuthorityError::UnlockFree));
        assert_eq!(auth.judge(2, &b, Action::Lock), Ok(Granted::Taken));
        assert!(matches!(auth.judge(1, &a, Action::Lock), Err(AuthorityError::HeldBy(h)) if h.as_str() == "b"));
    }

    #[test]
    fn a_bad_name_is_refused_but_for_an_e_stop_and_a_gone_holder_releases_the_lock() {
        let mut auth = Authority::new();
        assert_eq!(auth.judge(1, &[0; 32], Action::Lock), Err(AuthorityError::BadName(ClientNameError::Empty)));
        assert_eq!(auth.judge(1, &[0xff; 32], Action::Motion), Err(AuthorityError::BadName(ClientNameError::NotUtf8)));
        assert_eq!(auth.judge(1, &[0; 32], Action::EStop), Ok(Granted::Pass));
        assert_eq!(auth.judge(1, &name("a"), Action::Lock), Ok(Granted::Taken));
        assert_eq!(auth.release_unless(|id| id == 1), None);
        assert_eq!(auth.release_unless(|id| id == 2).map(|n| n.to_string()), Some("a".to_owned()));
        assert_eq!(auth.release_unless(|_| false), None);
        assert_eq!(auth.judge(2, &name("b"), Action::Lock), Ok(Granted::Taken));
    }
}
