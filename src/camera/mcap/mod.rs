//! MCAP recordings: the stereo pair as ROS 2 messages in one file that ROS 2 and
//! Foxglove tools read ([`writer`]), and the reading of such files — ripley's own and
//! other tools' — for replay ([`reader`]).

pub mod cdr;
pub mod reader;
pub mod ros;
pub mod writer;
