// The web layer's view of the closed-loop simulation (physics/): controller names, default gains,
// allowed ranges and summary keys. Implemented in web/simulate.cpp, the only web file that
// includes physics headers.
#pragma once

#include <nlohmann/json.hpp>

#include <array>
#include <string>
#include <vector>

namespace kneesim::web {

struct Gains {
  double kp_Nm_rad = 0;   // K_p of Eq. (21), N m/rad
  double kd_Nms_rad = 0;  // K_d of Eq. (21), N m s/rad
  double kf_Nms_rad = 0;  // K_f of Eq. (20), N m s/rad
};

// Allowed [min, max] of the adjustable numbers (the server's /api/parameters and validation).
struct Limits {
  std::array<double, 2> mass_kg{0.05, 20.0};
  std::array<double, 2> length_m{0.1, 1.2};
  std::array<double, 2> com_m{0.001, 1.2};  // and at most length_m
  std::array<double, 2> inertia_kgm2{0.0, 5.0};
  std::array<double, 2> foot_length_m{0.1, 0.4};
  std::array<double, 2> foot_toe_spring_m{0.0, 0.03};
  std::array<double, 2> foot_dorsiflexion_rad{-0.3, 0.3};
  std::array<double, 2> kp{0.0, 2000.0};
  std::array<double, 2> kd{0.0, 200.0};
  std::array<double, 2> kf{0.0, 2000.0};
};

std::vector<std::string> ControllerNames();
nlohmann::json ControllerDescriptions();  // {name: one line}
std::string DefaultController();
Gains DefaultGains();
Limits ParameterLimits();
std::vector<std::string> SummaryKeys();  // keys of a run's summary
std::string SimulationBackend();         // what runs the simulations (for /api/health)

}  // namespace kneesim::web
