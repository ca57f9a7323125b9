//! One file per defect a hostile tester found (issue 24), each named after what broke, each
//! failing on the code before its fix: the rapier way of keeping regressions.

#[path = "../common/mod.rs"]
mod common;

mod a_case_without_expectations_passed;
mod a_multiplexed_input_held_a_stale_value;
mod actuator_lag_below_the_step;
mod bus_check_passed_what_cannot_work;
mod ecu_cmd_run_as_exec;
mod endless_input_eats_memory;
mod fd_fault_ctrl_said_8_not_8;
mod idle_connections_locked_out_foxglove;
mod mcap_errors_did_not_name_the_file;
mod memory_grew_with_the_cases;
mod replay_named_no_line;
mod rollover_missed_by_the_verdict;
mod unstable_at_speed_accepted;
