//! The grounded situation model (seed 2.3, 2.4, 4.5): percepts in table coordinates,
//! 3-D object permanence, attributes a dialogue needs, the human's hands.

pub mod attributes;
pub mod config;
pub mod contact;
pub mod human;
pub mod model;
pub mod moment;
pub mod objecter;
pub mod shape;
pub mod track;
