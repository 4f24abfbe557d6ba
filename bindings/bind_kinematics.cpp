// softkoop._core.koopman.KinematicChains: the encoding q = κ(y) of tracking points into
// kinematic coordinates (cpp/include/softkoop/koopman/kinematic_chains.hpp). Thin layer:
// construction checks and the jacobian live in python/softkoop/kinematics.py.
#include "softkoop/koopman/kinematic_chains.hpp"

#include <pybind11/stl.h>

#include <string>
#include <vector>

#include "common.hpp"
#include "registry.hpp"

namespace softkoop::bindings {
namespace {

using softkoop::koopman::KinematicChains;

void bind_kinematics(py::module_& root) {
  py::module_ m = root.attr("koopman").cast<py::module_>();
  py::class_<KinematicChains>(m, "KinematicChains",
                              "Encoding of tracking-point positions into kinematic coordinates "
                              "(chains of segments: rotation vector and length per segment).")
      .def(py::init([](Index n_points, const std::vector<std::vector<Index>>& chains,
                       const py::array& base_frames, const std::vector<bool>& free_bases) {
             check_array(base_frames, "base_frames",
                         {static_cast<py::ssize_t>(chains.size()), 3, 3});
             std::vector<Mat3> frames;
             for (size_t c = 0; c < chains.size(); ++c) {
               py::array f = base_frames[py::int_(c)].cast<py::array>();
               frames.push_back(as_matrix(f, "base_frames", 3, 3));
             }
             return KinematicChains(n_points, chains, std::move(frames), free_bases);
           }),
           py::arg("n_points"), py::arg("chains"), py::arg("base_frames"), py::arg("free_bases"),
           "n_points tracking points; chains: point indices of each chain, base first; "
           "base_frames (n_chains, 3, 3): each base's frame (columns d1, d2, d3); free_bases: "
           "whether each base position is a coordinate.")
      .def(
          "encode",
          [](const KinematicChains& k, const py::array& Y) {
            const StridedMap y = as_matrix(Y, "Y", -1, k.n_outputs());
            RowMatX Q(y.rows(), k.n_coordinates());
            k.encode(RowMatX(y), Q);
            return Q;
          },
          py::arg("Y"),
          "Kinematic coordinates (S, n_coordinates) of positions Y (S, 3 n_points) [m].")
      .def(
          "decode",
          [](const KinematicChains& k, const py::array& Q, const py::array& base_positions) {
            const StridedMap q = as_matrix(Q, "Q", -1, k.n_coordinates());
            const StridedMap b = as_matrix(base_positions, "base_positions", k.n_chains(), 3);
            RowMatX Y(q.rows(), k.n_outputs());
            k.decode(RowMatX(q), RowMatX(b), Y);
            return Y;
          },
          py::arg("Q"), py::arg("base_positions"),
          "Positions Y (S, 3 n_points) [m] of coordinates Q (S, n_coordinates) by forward "
          "kinematics; base_positions (n_chains, 3): the fixed bases' positions (rows of free "
          "bases are not read).")
      .def_property_readonly("n_points", &KinematicChains::n_points)
      .def_property_readonly("n_outputs", &KinematicChains::n_outputs)
      .def_property_readonly("n_coordinates", &KinematicChains::n_coordinates);
}

}  // namespace

SOFTKOOP_BINDINGS(21, bind_kinematics);

}  // namespace softkoop::bindings
