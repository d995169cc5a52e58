// The simulated grasp trial's protocol (docs/simulation.md): every parameter in one struct, read
// from one JSON whose keys are the field names below; absent keys keep the stated defaults,
// unknown keys and out-of-range values are errors naming the file and the key. Torch-free.
#pragma once

#include <nlohmann/json_fwd.hpp>

#include <cstdint>
#include <string>

namespace hgf::sim {

struct SimOptions {
  // Physics.
  double timestep = 0.002;  // s (MuJoCo, semi-implicit Euler, elliptic friction cones)
  double gravity = 9.81;    // m/s², along −z of the object frame, switched on once closed
  double friction = 1.0;    // sliding friction coefficient of every pad-object contact
  double torsional_friction = 0.005;  // m (MuJoCo's condim-4 torsional coefficient)
  double impratio = 10;               // frictional-to-normal impedance ratio (less creep)
  // Object mass: `mass` kg when > 0, else the volume times `density` kg/m³.
  double density = 500;
  double mass = 0;
  // Gripper: force-controlled fingers (a Robotiq 2F-85 grips with 20..235 N; the range here).
  double grip_force = 100;     // N pressed by each finger pad
  double closing_speed = 0.2;  // m/s per finger when closing on nothing (sets the damping)
  double finger_mass = 0.2;    // kg per finger (lighter fingers rattle on impact)
  double palm_mass = 0.9;      // kg (the base is welded to a kinematic target)
  // Closing: until the fingers stall, at most close_time.
  double close_time = 1.0;    // s
  double stall_speed = 0.01;  // m/s: a finger that moved less than stall_speed * stall_time
  double stall_time = 0.04;   // s    within one window of this length has stalled
  double settle_time = 0.1;   // s with gravity on before the lift
  // Lift along +z (against gravity), minimum-jerk.
  double lift_height = 0.10;  // m
  double lift_time = 0.3;     // s (peak acceleration 5.77 h / T²: 6.4 m/s²)
  // Shake: one period of sin(2πu) − ½ sin(4πu) (zero speed and acceleration at its ends) along
  // each world axis and about each gripper axis, in an order and with signs from the seed.
  double shake_amplitude = 0.003;  // m  (peak acceleration 2.11 A (2πf)²: 6.2 m/s² at 5 Hz)
  double shake_angle = 0.1;        // rad (peak angular acceleration 2.11 θ (2πf)²: 208 rad/s²)
  double shake_frequency = 5;      // Hz
  double hold_time = 0.1;          // s at rest after the shake
  // Outcome rules.
  double collision_tolerance = 1e-4;  // m: deeper initial interpenetration = `collision`
  double loss_time = 0.03;            // s without contact on both pads = the hold is lost
  double eject_speed = 0.5;           // m/s object speed relative to the palm at loss: `ejected`
  double success_offset = 0.02;       // m: largest object displacement in the gripper frame
  uint64_t seed = 0;                  // trial i draws stream kSimTrial at index i
};

SimOptions sim_options_from_json(const nlohmann::json& j, const std::string& where);
SimOptions load_sim_options(const std::string& path);
nlohmann::json to_json(const SimOptions& o);
// Ranges (positive times and lengths, grip force in [20, 235] N, ...); errors name `where`.
void validate(const SimOptions& o, const std::string& where);

}  // namespace hgf::sim
