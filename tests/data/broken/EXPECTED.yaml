# Broken-file corpus: each file holds exactly one mistake, marked on its line
# with "# <-- mistake" (for a missing key: the line of the mapping that lacks
# it). This maps each file to a substring its error message must contain: the
# dotted key of the mistake, or, for a YAML syntax error, the problem class.
# Written from the planted mistakes, not from running the loader.
activation_distance_too_small.yaml: tasks[0].trigger.activation_distance
adjacent_target_and_radius.yaml: tasks[0].formation_radius
alpha_on_tbg_gain.yaml: tasks[0].gain.alpha
bad_yaml_syntax.yaml: invalid YAML syntax
boolean_number.yaml: obstacles[0].safety_distance
control_period_below_dt.yaml: simulation.control_period
control_period_not_multiple.yaml: simulation.control_period
delta_zero.yaml: tasks[0].gain.delta
duplicate_robot_name.yaml: robots[1].name
duplicate_task_after_expansion.yaml: tasks[1].name
duplicate_yaml_key.yaml: simulation.dt
empty_robots.yaml: robots
float_level.yaml: tasks[0].level
goal_target_several_robots.yaml: tasks[0].robots
goal_target_unknown_robot.yaml: tasks[0].targets.R5
infinite_duration.yaml: simulation.duration
level_zero.yaml: tasks[1].level
missing_radius.yaml: tasks[1].radius
missing_simulation.yaml: simulation
nan_value.yaml: robots[0].pose[0]
negative_damping.yaml: tasks[0].damping
negative_radius.yaml: tasks[1].radius
negative_transition_duration.yaml: tasks[0].transition.duration
non_increasing_times.yaml: obstacles[0].times[2]
pair_one_robot.yaml: tasks[0].robots
single_integrator_with_preset.yaml: robots[0].preset
speed_and_times.yaml: obstacles[0].times
string_number.yaml: simulation.duration
tasks_not_a_list.yaml: tasks
tbg_tf_not_after_t0.yaml: tasks[0].gain.tf
trigger_on_goal.yaml: tasks[0].trigger
undefined_obstacle.yaml: tasks[0].obstacle
undefined_robot.yaml: tasks[0].robots[1]
undefined_robot_in_pair.yaml: tasks[0].robots[1]
unicycle_without_axle_length.yaml: robots[0].axle_length
unknown_gain_type.yaml: tasks[0].gain.type
unknown_integrator.yaml: simulation.integrator
unknown_model.yaml: robots[0].model
unknown_policy.yaml: tasks[0].trigger.policy
unknown_preset.yaml: robots[1].preset
unknown_task_key.yaml: tasks[0].gian
unknown_task_kind.yaml: tasks[0].kind
unknown_top_level_key.yaml: simulaton
unknown_transition_shape.yaml: tasks[0].transition.shape
unused_level_override.yaml: levels.3
variance_one_robot.yaml: tasks[0].robots
variant_bad_merged_value.yaml: variants[0].tasks.avoid.transition.duration
variant_bad_name.yaml: variants[0].name
variant_duplicate_name.yaml: variants[1].name
variant_unknown_key.yaml: variants[0].remove_task
variant_unknown_obstacle.yaml: variants[0].obstacles.O2
variant_unknown_remove_task.yaml: variants[0].remove_tasks[0]
variant_unknown_task.yaml: variants[0].tasks.reech
velocity_and_waypoints.yaml: obstacles[0].waypoints
waypoints_without_timing.yaml: obstacles[0]
window_end_before_start.yaml: tasks[0].active.end
wrong_pose_length.yaml: robots[0].pose
zero_speed.yaml: obstacles[0].speed
yield_to_untriggered.yaml: tasks[1].yield_to
rejoin_without_yield.yaml: tasks[0].rejoin_time
yield_to_unknown_task.yaml: tasks[1].yield_to
tbg_tf_tiny.yaml: tasks[0].gain.tf
formation_radius_overflow.yaml: tasks[0].formation_radius
transition_cap_too_large.yaml: simulation.transition_cap
transition_cap_21.yaml: simulation.transition_cap
too_many_steps.yaml: simulation.duration
dt_tiny_not_multiple.yaml: simulation.control_period
waypoint_speed_tiny.yaml: obstacles[0].speed
variant_null_misspelt_key.yaml: variants[0].obstacles.cart.veloity
task_name_too_long.yaml: tasks[0].name
deep_nesting.yaml: nested too deeply
alias_bomb.yaml: too large
waypoint_times_subnormal.yaml: obstacles[0].times[0]
waypoint_speed_same_time.yaml: obstacles[0].speed
rejoin_time_tiny.yaml: tasks[1].rejoin_time
