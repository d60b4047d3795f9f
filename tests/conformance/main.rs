//! The conformance kit's own tests (`dh::testkit`): every built-in plug-in passes every
//! check (`builtins`), and for each check a deliberately broken plug-in fails it, with an
//! error naming the check (`broken`); and the built-in controllers' control steps do not
//! allocate (`control_steps`).
//!
//! One test binary with the kit's counting allocator installed, for the no-allocation
//! checks; it counts only while a check measures, on the measuring thread.

dh::testkit::counting_allocator!();

mod broken;
mod builtins;
mod control_steps;
mod fault_steps;
mod paper_setup;
