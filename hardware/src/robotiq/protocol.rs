//! The Robotiq URCap's ASCII socket: one command a line, `SET NAME VALUE` answered `ack`,
//! `GET NAME` answered `NAME VALUE`.

/// A gripper variable of the URCap's socket.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Var {
    /// Activation request (0 reset, 1 activate).
    Act,
    /// Automatic release (0 normal).
    Atr,
    /// Go-to request: move to `POS` (1) or stop (0).
    Gto,
    /// The position requested (write), the actual position (read): 0 open, 255 closed.
    Pos,
    /// The echo of the requested position.
    Pre,
    /// The speed (0 slowest, 255 fastest).
    Spe,
    /// The force (0 least, 255 most).
    For,
    /// The gripper's status: 0 reset, 1 activating, 3 active.
    Sta,
    /// The object detection: 0 moving, 1 stopped on an object while opening, 2 while
    /// closing, 3 at the requested position.
    Obj,
    /// The fault code (0 none).
    Flt,
}

impl Var {
    /// Every variable.
    pub const ALL: [Self; 10] = [
        Self::Act,
        Self::Atr,
        Self::Gto,
        Self::Pos,
        Self::Pre,
        Self::Spe,
        Self::For,
        Self::Sta,
        Self::Obj,
        Self::Flt,
    ];

    /// Its name on the wire.
    pub fn name(self) -> &'static str {
        match self {
            Self::Act => "ACT",
            Self::Atr => "ATR",
            Self::Gto => "GTO",
            Self::Pos => "POS",
            Self::Pre => "PRE",
            Self::Spe => "SPE",
            Self::For => "FOR",
            Self::Sta => "STA",
            Self::Obj => "OBJ",
            Self::Flt => "FLT",
        }
    }

    /// The variable of a wire name.
    pub fn parse(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|v| v.name() == name)
    }
}

/// The gripper's status (`STA`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    /// Reset (or not activated).
    Reset,
    /// Activating (the activation stroke).
    Activating,
    /// Active: it follows commands.
    Active,
}

impl Status {
    /// The status of a `STA` value (2 is unused: `None`).
    pub fn of(value: u8) -> Option<Self> {
        match value {
            0 => Some(Self::Reset),
            1 => Some(Self::Activating),
            3 => Some(Self::Active),
            _ => None,
        }
    }

    /// Its value.
    pub fn value(self) -> u8 {
        match self {
            Self::Reset => 0,
            Self::Activating => 1,
            Self::Active => 3,
        }
    }
}

/// What the fingers' motion found (`OBJ`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ObjectStatus {
    /// Moving towards the requested position.
    Moving,
    /// Stopped on an object while opening (an inner grip).
    StoppedOpening,
    /// Stopped on an object while closing: something is held.
    StoppedClosing,
    /// At the requested position: nothing in the way.
    AtPosition,
}

impl ObjectStatus {
    /// The status of an `OBJ` value.
    pub fn of(value: u8) -> Option<Self> {
        match value {
            0 => Some(Self::Moving),
            1 => Some(Self::StoppedOpening),
            2 => Some(Self::StoppedClosing),
            3 => Some(Self::AtPosition),
            _ => None,
        }
    }

    /// Its value.
    pub fn value(self) -> u8 {
        match self {
            Self::Moving => 0,
            Self::StoppedOpening => 1,
            Self::StoppedClosing => 2,
            Self::AtPosition => 3,
        }
    }
}

/// What a fault code (`FLT`) means, from Robotiq's manual; `None` for 0 (no fault).
pub fn fault_meaning(code: u8) -> Option<&'static str> {
    Some(match code {
        0 => return None,
        0x05 => "action delayed: the activation must complete first",
        0x07 => "the activation bit must be set before an action",
        0x08 => "maximum operating temperature exceeded: wait for it to cool down",
        0x09 => "no communication for at least 1 s",
        0x0A => "under the minimum operating voltage",
        0x0B => "automatic release in progress",
        0x0C => "internal fault: contact Robotiq",
        0x0D => "activation fault: check that nothing blocks the fingers",
        0x0E => "overcurrent: the fingers were blocked",
        0x0F => "automatic release completed",
        _ => "an unknown fault code",
    })
}

/// A command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Command {
    /// `SET NAME VALUE`.
    Set(Var, u8),
    /// `GET NAME`.
    Get(Var),
}

impl Command {
    /// The line, without its newline.
    pub fn line(self) -> String {
        match self {
            Self::Set(v, x) => format!("SET {} {x}", v.name()),
            Self::Get(v) => format!("GET {}", v.name()),
        }
    }

    /// Parses a line (without its newline); why not, when it is not a command.
    pub fn parse(line: &str) -> Result<Self, String> {
        let mut words = line.split_whitespace();
        let (verb, name) = (words.next(), words.next());
        let var = |name: Option<&str>| {
            let name = name.ok_or("no variable")?;
            Var::parse(name).ok_or_else(|| format!("unknown variable `{name}`"))
        };
        match verb {
            Some("GET") => {
                let v = var(name)?;
                match words.next() {
                    None => Ok(Self::Get(v)),
                    Some(extra) => Err(format!("GET {}: unexpected `{extra}`", v.name())),
                }
            }
            Some("SET") => {
                let v = var(name)?;
                let value = words.next().ok_or("SET without a value")?;
                let value: u8 = value
                    .parse()
                    .map_err(|_| format!("SET {}: `{value}` is not 0 to 255", v.name()))?;
                match words.next() {
                    None => Ok(Self::Set(v, value)),
                    Some(extra) => Err(format!("SET {}: unexpected `{extra}`", v.name())),
                }
            }
            Some(other) => Err(format!("unknown command `{other}`")),
            None => Err("an empty line".into()),
        }
    }
}

/// The value of a `GET` reply (`NAME VALUE`), checked against the variable asked for.
pub fn parse_get_reply(var: Var, reply: &str) -> Result<u8, String> {
    let mut words = reply.split_whitespace();
    match (words.next(), words.next(), words.next()) {
        (Some(name), Some(value), None) if name == var.name() => value
            .parse()
            .map_err(|_| format!("`{reply}`: `{value}` is not 0 to 255")),
        _ => Err(format!("`{reply}` is not a reply to GET {}", var.name())),
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn commands_and_replies_round_trip_and_bad_ones_say_why() {
        for v in Var::ALL {
            for c in [Command::Get(v), Command::Set(v, 255), Command::Set(v, 0)] {
                assert_eq!(Command::parse(&c.line()), Ok(c));
            }
            assert_eq!(parse_get_reply(v, &format!("{} 42", v.name())), Ok(42));
        }
        assert_eq!(
            Command::parse("SET POS 100"),
            Ok(Command::Set(Var::Pos, 100))
        );
        for (bad, why) in [
            ("", "empty"),
            ("PUT POS 1", "unknown command `PUT`"),
            ("GET XYZ", "unknown variable `XYZ`"),
            ("SET POS 256", "is not 0 to 255"),
            ("SET POS -1", "is not 0 to 255"),
            ("SET POS", "without a value"),
            ("GET POS 3", "unexpected `3`"),
        ] {
            let e = Command::parse(bad).unwrap_err();
            assert!(e.contains(why), "{bad}: {e}");
        }
        assert!(parse_get_reply(Var::Pos, "OBJ 3").is_err());
        assert!(parse_get_reply(Var::Pos, "ack").is_err());
        assert!(parse_get_reply(Var::Pos, "POS 300").is_err());
        assert_eq!(Status::of(3), Some(Status::Active));
        assert_eq!(Status::of(2), None);
        assert_eq!(ObjectStatus::of(2), Some(ObjectStatus::StoppedClosing));
        assert_eq!(fault_meaning(0), None);
        assert!(fault_meaning(0x0E).is_some_and(|m| m.contains("overcurrent")));
    }
}
