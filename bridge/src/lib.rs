//! What tandem-bridge and its floor, tandem-zenoh-floor, share: the Zenoh
//! session and the loop's QoS, declared once, so the floor times exactly
//! what the bridge rides on and the two cannot drift apart.

pub mod session;
