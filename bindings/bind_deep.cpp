// softkoop._core.deep: the deep Koopman autoencoder core (cpp/.../koopman/deep/), bound once
// per precision as Network64 / Network32 with a matching Windows64 / Windows32 data set.
// Arrays cross the boundary as float64 numpy arrays with one sample per row, (n, features)
// C-order, which is exactly the core's (features × n) column-major layout.
#include "softkoop/koopman/deep/trainer.hpp"

#include <limits>
#include <optional>

#include "common.hpp"
#include "registry.hpp"

namespace softkoop::bindings {
namespace {

namespace kd = softkoop::koopman::deep;

// A C-contiguous float64 view/copy of `a` after checking dtype and shape. The dtype test is
// by equivalence, not identity: float64 arrays that went through pickle carry a distinct
// (equal) dtype object, which common.hpp's check_array (identity test) rejects.
py::array_t<double, py::array::c_style> checked_f64(const py::array& a, const char* name,
                                                    std::initializer_list<py::ssize_t> shape) {
  check_array(a, name, shape);
  return py::array_t<double, py::array::c_style>::ensure(a);
}

// Copy a (n, k) float64 array into a (k × n) core matrix of scalar S.
template <class S>
kd::MatT<S> samples_to_matrix(const py::array& a, const char* name, py::ssize_t k) {
  auto c = checked_f64(a, name, {-1, k});
  Eigen::Map<const MatX> M(c.data(), c.shape(1), c.shape(0));
  return M.template cast<S>();
}

// (k × n) core matrix → new (n, k) float64 array.
template <class S>
py::array_t<double> matrix_to_samples(const kd::MatT<S>& M) {
  py::array_t<double> out({static_cast<py::ssize_t>(M.cols()), static_cast<py::ssize_t>(M.rows())});
  Eigen::Map<MatX>(out.mutable_data(), M.rows(), M.cols()) = M.template cast<double>();
  return out;
}

template <class S>
py::array_t<double> vector_to_array(const kd::VecT<S>& v) {
  py::array_t<double> out(static_cast<py::ssize_t>(v.size()));
  Eigen::Map<VecX>(out.mutable_data(), v.size()) = v.template cast<double>();
  return out;
}

template <class S>
kd::VecT<S> array_to_vector(const py::array& a, const char* name, py::ssize_t n) {
  auto c = checked_f64(a, name, {n});
  return Eigen::Map<const VecX>(c.data(), n).template cast<S>();
}

py::dict parts_to_dict(const kd::LossParts& L) {
  py::dict d;
  d["loss"] = L.total;
  d["reconstruction"] = L.reconstruction;
  d["prediction"] = L.prediction;
  d["metric"] = L.metric;
  d["regularization"] = L.regularization;
  return d;
}

py::dict report_to_dict(const kd::EpochReport& r) {
  py::dict d = parts_to_dict(r.train);
  d["epoch"] = r.epoch;
  d["batches"] = r.batches;
  d["seconds"] = r.seconds;
  return d;
}

// Model + optimiser state + trainer (the trainer owns the worker threads).
template <class S>
struct Network {
  kd::KoopmanAutoencoder<S> model;
  kd::AdamState<S> adam;
  int epochs_done = 0;
  std::unique_ptr<kd::Trainer<S>> trainer;

  Network(kd::Architecture arch, kd::LossWeights w, std::uint64_t seed, int threads)
      : model(std::move(arch), seed), trainer(std::make_unique<kd::Trainer<S>>(model, w, threads)) {
    adam.reset(model.n_parameters());
  }
};

template <class S>
void bind_precision(py::module_& m, const std::string& suffix) {
  using Net = Network<S>;
  using Win = kd::TrajectoryWindows<S>;

  py::class_<Win>(m, ("Windows" + suffix).c_str(),
                  "Training windows (y_k..y_{k+S}, u_k..u_{k+S-1}) inside trajectories.")
      .def(py::init([](const py::array& Y, const py::array& U, const std::vector<Index>& lengths,
                       py::ssize_t p, py::ssize_t m_in, int n_steps) {
             auto y = samples_to_matrix<S>(Y, "Y", p);
             auto u = samples_to_matrix<S>(U, "U", m_in);
             return without_gil([&] {
               return std::make_unique<Win>(std::move(y), std::move(u), lengths, n_steps);
             });
           }),
           py::arg("Y"), py::arg("U"), py::arg("lengths"), py::arg("n_outputs"),
           py::arg("n_inputs"), py::arg("n_steps"),
           "Y (sum(T_i+1), p) and U (sum(T_i), m): trajectories stacked along axis 0.")
      .def("__len__", &Win::size)
      .def_property_readonly("n_steps", &Win::n_steps);

  py::class_<Net>(m, ("Network" + suffix).c_str(),
                  "Deep Koopman autoencoder with control; parameters in one flat vector.")
      .def(py::init([](Index p, Index m_in, std::vector<Index> enc, std::vector<Index> dec,
                       const std::string& activation, double lambda1, double lambda2,
                       double weight_decay, int n_steps, std::uint64_t seed, int threads,
                       bool state_inclusive, Index n_decoded, bool bilinear,
                       std::shared_ptr<kd::KinematicDecoder> kinematic) {
             kd::Architecture a;
             a.bilinear = bilinear;
             a.kinematic = std::move(kinematic);
             a.state_inclusive = state_inclusive;
             a.n_decoded = n_decoded;
             a.n_outputs = p;
             a.n_inputs = m_in;
             a.encoder = std::move(enc);
             a.decoder = std::move(dec);
             a.activation = kd::parse_activation(activation);
             kd::LossWeights w;
             w.lambda1 = lambda1;
             w.lambda2 = lambda2;
             w.weight_decay = weight_decay;
             w.n_steps = n_steps;
             return std::make_unique<Net>(std::move(a), w, seed, threads);
           }),
           py::arg("n_outputs"), py::arg("n_inputs"), py::arg("encoder"), py::arg("decoder"),
           py::arg("activation"), py::arg("lambda1"), py::arg("lambda2"), py::arg("weight_decay"),
           py::arg("n_steps"), py::arg("seed"), py::arg("threads"),
           py::arg("state_inclusive") = false, py::arg("n_decoded") = 0,
           py::arg("bilinear") = false, py::arg("kinematic") = nullptr,
           "state_inclusive: z = [x; phi(x)], Koopman bias, decoder = first n_decoded rows of x "
           "plus the decoder MLP of phi (autoencoder.hpp). bilinear: z+ = K z + B u + "
           "sum_i u_i H_i z (block 'H' = [H_1 ... H_m], zero-initialised). kinematic: a "
           "KinematicDecoder head after the decoder MLP (thesis network only).")
      .def_property_readonly("n_parameters", [](const Net& n) { return n.model.n_parameters(); })
      .def_property_readonly("latent", [](const Net& n) { return n.model.latent(); })
      .def_property_readonly("n_decoded",
                             [](const Net& n) { return n.model.architecture().decoded(); })
      .def_property_readonly("state_inclusive",
                             [](const Net& n) { return n.model.architecture().state_inclusive; })
      .def_property_readonly("bilinear",
                             [](const Net& n) { return n.model.architecture().bilinear; })
      .def_property_readonly("threads", [](const Net& n) { return n.trainer->threads(); })
      .def_property(
          "epochs_done", [](const Net& n) { return n.epochs_done; },
          [](Net& n, int e) {
            if (e < 0) throw InvalidArgument("epochs_done: must be >= 0");
            n.epochs_done = e;
          })
      .def_property_readonly(
          "layout",
          [](const Net& n) {
            py::list out;
            for (const auto& b : n.model.layout())
              out.append(py::make_tuple(b.name, b.rows, b.cols, b.offset, b.decayed));
            return out;
          },
          "List of (name, rows, cols, offset, decayed); blocks are column-major in the vector.")
      .def("get_parameters", [](const Net& n) { return vector_to_array<S>(n.model.parameters()); })
      .def(
          "set_parameters",
          [](Net& n, const py::array& theta) {
            n.model.set_parameters(array_to_vector<S>(theta, "parameters", n.model.n_parameters()));
          },
          py::arg("theta"))
      .def("get_adam",
           [](const Net& n) {
             return py::make_tuple(vector_to_array<S>(n.adam.m), vector_to_array<S>(n.adam.v),
                                   n.adam.step);
           })
      .def(
          "set_adam",
          [](Net& n, const py::array& m1, const py::array& v, long step) {
            const auto np = static_cast<py::ssize_t>(n.model.n_parameters());
            auto mm = array_to_vector<S>(m1, "adam_m", np);
            auto vv = array_to_vector<S>(v, "adam_v", np);
            if (step < 0 || !mm.allFinite() || !vv.allFinite() || (vv.array() < 0).any())
              throw InvalidArgument("adam state: step must be >= 0, moments finite, v >= 0");
            n.adam.m = std::move(mm);
            n.adam.v = std::move(vv);
            n.adam.step = step;
          },
          py::arg("m"), py::arg("v"), py::arg("step"))
      .def(
          "loss_and_grad",
          [](Net& n, const Win& data, std::optional<std::vector<Index>> ids, bool with_grad) {
            std::vector<Index> all;
            if (!ids) {
              all.resize(static_cast<std::size_t>(data.size()));
              for (Index i = 0; i < data.size(); ++i) all[static_cast<std::size_t>(i)] = i;
            }
            const std::vector<Index>& use = ids ? *ids : all;
            kd::VecT<S> g;
            kd::LossParts L = without_gil([&] {
              return n.trainer->loss_and_grad(data, use.data(), static_cast<Index>(use.size()),
                                              with_grad ? &g : nullptr);
            });
            py::object grad = with_grad ? py::object(vector_to_array<S>(g)) : py::none();
            return py::make_tuple(parts_to_dict(L), grad);
          },
          py::arg("data"), py::arg("ids") = py::none(), py::arg("with_grad") = true,
          "Loss parts of the windows `ids` (default all) as one minibatch and dL/dtheta.")
      .def(
          "evaluate",
          [](Net& n, const Win& data, Index chunk) {
            return parts_to_dict(without_gil([&] { return n.trainer->evaluate(data, chunk); }));
          },
          py::arg("data"), py::arg("chunk") = 4096)
      .def(
          "fit",
          [](Net& n, const Win& data, int epochs, Index batch_size, std::uint64_t seed, double lr,
             double beta1, double beta2, double eps, py::object on_epoch, py::object on_batch,
             double koopman_max_norm, std::optional<std::vector<double>> gradient_mask,
             double divergence_factor, double divergence_reference) {
            kd::FitOptions opt;
            opt.koopman_max_norm = koopman_max_norm;
            opt.divergence_factor = divergence_factor;
            opt.divergence_reference = divergence_reference;
            if (gradient_mask) opt.gradient_mask = std::move(*gradient_mask);
            opt.epochs = epochs;
            opt.batch_size = batch_size;
            opt.seed = seed;
            opt.adam.lr = lr;
            opt.adam.beta1 = beta1;
            opt.adam.beta2 = beta2;
            opt.adam.eps = eps;
            // Both callbacks re-take the GIL; the batch one also turns Ctrl-C into
            // KeyboardInterrupt (progress_adapter calls PyErr_CheckSignals).
            ProgressCallback batch_cb = progress_adapter(std::move(on_batch));
            auto holder = std::make_shared<PyCallable>(std::move(on_epoch));
            kd::EpochCallback epoch_cb = [holder](const kd::EpochReport& r) -> bool {
              py::gil_scoped_acquire gil;
              if (PyErr_CheckSignals() != 0) throw py::error_already_set();
              if (holder->get().is_none()) return true;
              py::object res = holder->get()(report_to_dict(r));
              return res.is_none() ? true : res.cast<bool>();
            };
            auto reports = without_gil([&] {
              return n.trainer->fit(data, opt, n.adam, n.epochs_done, epoch_cb, batch_cb);
            });
            py::list out;
            for (const auto& r : reports) out.append(report_to_dict(r));
            return out;
          },
          py::arg("data"), py::arg("epochs"), py::arg("batch_size"), py::arg("seed"), py::arg("lr"),
          py::arg("beta1"), py::arg("beta2"), py::arg("eps"), py::arg("on_epoch") = py::none(),
          py::arg("on_batch") = py::none(), py::arg("koopman_max_norm") = 0.0,
          py::arg("gradient_mask") = py::none(), py::arg("divergence_factor") = 0.0,
          py::arg("divergence_reference") = std::numeric_limits<double>::infinity(),
          "Minibatch Adam until `epochs` epochs are done in total (GIL released). "
          "divergence_factor > 0: raise TrainingDiverged when a minibatch loss exceeds it times "
          "max(lowest loss of this call or divergence_reference, 1).")
      .def(
          "encode",
          [](const Net& n, const py::array& Y) {
            auto y = samples_to_matrix<S>(Y, "Y", n.model.architecture().n_outputs);
            return matrix_to_samples<S>(without_gil([&] { return n.model.encode(y); }));
          },
          py::arg("Y"), "psi(Y): (n, p) -> (n, N).")
      .def(
          "decode",
          [](const Net& n, const py::array& Z) {
            auto z = samples_to_matrix<S>(Z, "Z", n.model.latent());
            return matrix_to_samples<S>(without_gil([&] { return n.model.decode(z); }));
          },
          py::arg("Z"), "psi^-1(Z): (n, N) -> (n, p).")
      .def(
          "rollout_latent",
          [](const Net& n, const py::array& Z0, const py::array& U) {
            const Index N = n.model.latent(), m_in = n.model.architecture().n_inputs;
            auto uc = checked_f64(U, "U", {-1, -1, m_in});
            auto z0 = samples_to_matrix<S>(Z0, "z0", N);
            if (uc.shape(0) != z0.cols())
              throw InvalidArgument("U: expected one input sequence per initial state");
            const Index T = uc.shape(1);
            kd::MatT<S> u = Eigen::Map<const MatX>(uc.data(), m_in, z0.cols() * T).cast<S>();
            auto Z = without_gil([&] { return n.model.rollout_latent(z0, u, T); });
            py::array_t<double> out({static_cast<py::ssize_t>(z0.cols()),
                                     static_cast<py::ssize_t>(T + 1), static_cast<py::ssize_t>(N)});
            Eigen::Map<MatX>(out.mutable_data(), N, Z.cols()) = Z.template cast<double>();
            return out;
          },
          py::arg("z0"), py::arg("U"),
          "Latent rollout: z0 (n_traj, N), U (n_traj, T, m) -> (n_traj, T+1, N).");
}

void bind_kinematics(py::module_& m) {
  using FK = kd::ForwardKinematics;
  py::class_<FK, std::shared_ptr<FK>>(
      m, "ForwardKinematics",
      "Exact forward kinematics of tracking-point chains (forward_kinematics.hpp), the map of "
      "softkoop.kinematics.KinematicChains.decode, and its vector-Jacobian product.")
      .def(py::init([](Index n_points, std::vector<std::vector<Index>> chains,
                       const py::array& base_frames, std::vector<std::optional<py::array>> fixed) {
             const auto nc = static_cast<py::ssize_t>(chains.size());
             auto F = checked_f64(base_frames, "base_frames", {nc, 3, 3});
             std::vector<Eigen::Matrix3d> frames;
             for (py::ssize_t c = 0; c < nc; ++c)  // C order: row-major 3 × 3 blocks
               frames.push_back(Eigen::Map<const Eigen::Matrix3d>(F.data() + 9 * c).transpose());
             std::vector<std::optional<Eigen::Vector3d>> bases;
             for (auto& b : fixed) {
               if (!b) {
                 bases.emplace_back(std::nullopt);
                 continue;
               }
               auto v = checked_f64(*b, "fixed_bases", {3});
               bases.emplace_back(Eigen::Vector3d(v.data()[0], v.data()[1], v.data()[2]));
             }
             return std::make_shared<FK>(n_points, std::move(chains), std::move(frames),
                                         std::move(bases));
           }),
           py::arg("n_points"), py::arg("chains"), py::arg("base_frames"), py::arg("fixed_bases"))
      .def_property_readonly("n_coordinates", &FK::n_coordinates)
      .def_property_readonly("n_outputs", &FK::n_outputs)
      .def(
          "forward",
          [](const FK& fk, const py::array& Q) {
            auto q = samples_to_matrix<double>(Q, "Q", fk.n_coordinates());
            kd::MatT<double> y(fk.n_outputs(), q.cols());
            without_gil([&] { fk.forward(q.data(), q.rows(), q.cols(), y.data(), y.rows()); });
            return matrix_to_samples<double>(y);
          },
          py::arg("Q"), "Positions Y (n, 3 n_points) of coordinates Q (n, n_coordinates).")
      .def(
          "backward",
          [](const FK& fk, const py::array& Q, const py::array& G) {
            auto q = samples_to_matrix<double>(Q, "Q", fk.n_coordinates());
            auto g = samples_to_matrix<double>(G, "G", fk.n_outputs());
            if (g.cols() != q.cols()) throw InvalidArgument("G: expected one row per row of Q");
            kd::MatT<double> d(fk.n_coordinates(), q.cols());
            without_gil([&] {
              fk.backward(q.data(), q.rows(), q.cols(), g.data(), g.rows(), d.data(), d.rows());
            });
            return matrix_to_samples<double>(d);
          },
          py::arg("Q"), py::arg("G"), "J(Q)^T G per row: (n, n_coordinates).");
  py::class_<kd::KinematicDecoder, std::shared_ptr<kd::KinematicDecoder>>(
      m, "KinematicDecoder",
      "Decoder head: scaled bending state (+ residual) -> scaled outputs by exact forward "
      "kinematics (kinematic_decoder.hpp).")
      .def(py::init([](std::shared_ptr<FK> fk, Index n_blocks, bool residual,
                       const py::array& y_centre, const py::array& y_half_range,
                       const py::array& q_centre, const py::array& q_half_range) {
             if (!fk) throw InvalidArgument("kinematics: expected a ForwardKinematics");
             const auto no = static_cast<py::ssize_t>(n_blocks * fk->n_outputs());
             const auto nq = static_cast<py::ssize_t>(fk->n_coordinates());
             return std::make_shared<kd::KinematicDecoder>(
                 fk, n_blocks, residual, array_to_vector<double>(y_centre, "y_centre", no),
                 array_to_vector<double>(y_half_range, "y_half_range", no),
                 array_to_vector<double>(q_centre, "q_centre", nq),
                 array_to_vector<double>(q_half_range, "q_half_range", nq));
           }),
           py::arg("kinematics"), py::arg("n_blocks"), py::arg("residual"), py::arg("y_centre"),
           py::arg("y_half_range"), py::arg("q_centre"), py::arg("q_half_range"))
      .def_property_readonly("input_rows", &kd::KinematicDecoder::input_rows)
      .def_property_readonly("output_rows", &kd::KinematicDecoder::output_rows);
}

void bind_deep(py::module_& root) {
  py::module_ m = root.def_submodule("deep", "Deep Koopman autoencoder core (C++ training loop).");
  // TrainingDiverged(RuntimeError) with attributes epoch (1-based) and batch (0-based).
  static PyObject* diverged = nullptr;  // owned by the module for the interpreter's lifetime
  diverged = PyErr_NewExceptionWithDoc(
      "softkoop._core.deep.TrainingDiverged",
      "Training produced a non-finite loss or gradient; attributes epoch and batch. The model "
      "was restored to the end of the last complete epoch.",
      PyExc_RuntimeError, nullptr);
  m.attr("TrainingDiverged") = py::handle(diverged);
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const kd::TrainingDiverged& e) {
      py::object inst = py::reinterpret_borrow<py::object>(diverged)(e.what());
      inst.attr("epoch") = e.epoch();
      inst.attr("batch") = e.batch();
      PyErr_SetObject(diverged, inst.ptr());
    }
  });
  m.def(
      "kernel_isa",
      [](const std::string& dtype) -> std::string {
        if (dtype == "float64") return kd::kernels::table<double>().isa;
        if (dtype == "float32") return kd::kernels::table<float>().isa;
        throw InvalidArgument("dtype: expected 'float64' or 'float32', got '" + dtype + "'");
      },
      py::arg("dtype") = "float64",
      "Instruction set of the dense kernels in use ('baseline', 'avx2' or 'avx512').");
  bind_kinematics(m);
  bind_precision<double>(m, "64");
  bind_precision<float>(m, "32");
}

}  // namespace

SOFTKOOP_BINDINGS(30, bind_deep);

}  // namespace softkoop::bindings
