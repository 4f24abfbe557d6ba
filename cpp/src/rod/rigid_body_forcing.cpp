// Float order follows PyElastica 1.0.0's external-forces definitions on a (3, 1) body array: whole-vector
// additions in the order the Python code makes them, products left to right.
#include "softkoop/rod/rigid_body_forcing.hpp"

#include <algorithm>
#include <cmath>
#include <string>

#include "softkoop/common/checks.hpp"
#include "softkoop/rod/sinusoidal_endpoint_forces.hpp"

namespace softkoop::rod {

namespace {
void require_body(int body) { require(body >= 0, "body: index must be >= 0"); }
}  // namespace

RigidBodyForcing RigidBodyForcing::endpoint_forces(int body, const Vec3& start, const Vec3& end,
                                                   double ramp_up_time) {
  require_body(body);
  require(start.allFinite() && end.allFinite(), "start_force/end_force: must be finite");
  require(ramp_up_time > 0 && std::isfinite(ramp_up_time), "ramp_up_time: must be > 0");
  RigidBodyForcing f(Kind::EndpointForces, body);
  f.a_ = start;
  f.b_ = end;
  f.ramp_ = ramp_up_time;
  return f;
}

RigidBodyForcing RigidBodyForcing::with_vector(Kind kind, int body, const Vec3& v,
                                               const char* what) {
  require_body(body);
  require(v.allFinite(), std::string(what) + ": must be finite");
  RigidBodyForcing f(kind, body);
  f.a_ = v;
  return f;
}

RigidBodyForcing RigidBodyForcing::uniform_forces(int body, const Vec3& force) {
  return with_vector(Kind::UniformForces, body, force, "force");
}

RigidBodyForcing RigidBodyForcing::uniform_torques(int body, const Vec3& torque) {
  return with_vector(Kind::UniformTorques, body, torque, "torque");
}

RigidBodyForcing RigidBodyForcing::endpoint_forces_sinusoidal(int body, double start_force_mag,
                                                              double end_force_mag,
                                                              double ramp_up_time,
                                                              const Vec3& normal,
                                                              const Vec3& roll) {
  require_body(body);
  check_sinusoidal_endpoint_arguments(start_force_mag, end_force_mag, ramp_up_time, normal, roll);
  RigidBodyForcing f(Kind::EndpointForcesSinusoidal, body);
  f.a_ = normal;
  f.b_ = roll;
  f.s_ = start_force_mag;
  f.e_ = end_force_mag;
  f.ramp_ = ramp_up_time;
  return f;
}

std::string RigidBodyForcing::name() const {
  switch (kind_) {
    case Kind::EndpointForces: return "EndpointForces (rigid body)";
    case Kind::UniformForces: return "UniformForces (rigid body)";
    case Kind::UniformTorques: return "UniformTorques (rigid body)";
    case Kind::EndpointForcesSinusoidal: return "EndpointForcesSinusoidal (rigid body)";
  }
  return "rigid-body forcing";
}

void RigidBodyForcing::apply(std::vector<Rod>&, double) {
  require(false, name() + ": the system has no free bodies");
}

void RigidBodyForcing::apply_with_bodies(std::vector<Rod>&, std::vector<RigidBody>& bodies,
                                         double time) {
  RigidBody& body = bodies.at(body_);
  Vec3& f = body.external_forces;
  switch (kind_) {
    case Kind::EndpointForces: {
      const double factor = std::min(1.0, time / ramp_);
      f += a_ * factor;
      f += b_ * factor;
      return;
    }
    case Kind::UniformForces:
      f += a_;
      f -= 0.5 * a_;
      f -= 0.5 * a_;
      return;
    case Kind::UniformTorques: {
      const Mat3R& q = body.directors;
      Vec3 t;
      for (int i = 0; i < 3; ++i)
        t[i] = ((0.0 + q(i, 0) * a_[0]) + q(i, 1) * a_[1]) + q(i, 2) * a_[2];
      body.external_torques += t;
      return;
    }
    case Kind::EndpointForcesSinusoidal: {
      const auto [start, end] = sinusoidal_endpoint_forces_at(s_, e_, ramp_, a_, b_, time);
      f += start;
      f += end;
      return;
    }
  }
}

}  // namespace softkoop::rod
