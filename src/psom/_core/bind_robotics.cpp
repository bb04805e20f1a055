// Python bindings of psom/robotics.hpp (psom._core.robotics_*): the chain, the arm and its
// exact refinement, the rigid-frame check. psom.robotics validates what users pass; these
// functions check only shapes and dtypes (a wrong one raises TypeError from nanobind) and
// release the GIL around every batch.
#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/tuple.h>

#include <psom/robotics.hpp>

#include "bindings.hpp"

namespace nb = nanobind;
namespace rb = psom::robotics;
using psom::index_t;

namespace {

template <class T, std::ptrdiff_t... Shape>
using In = nb::ndarray<const T, nb::numpy, nb::c_contig, nb::device::cpu, nb::shape<Shape...>>;
template <class T, std::ptrdiff_t... Shape>
using Out = nb::ndarray<T, nb::numpy, nb::c_contig, nb::device::cpu, nb::shape<Shape...>>;

using Frames = In<double, -1, 4, 4>;

void require(bool ok, const std::string& what) {
    if (!ok) throw nb::value_error(what.c_str());
}

rb::Chain make_chain(In<double, -1, 4, 4> consts, In<std::int64_t, -1> axes,
                     In<double, -1> signs) {
    const index_t n = static_cast<index_t>(axes.shape(0));
    require(static_cast<index_t>(consts.shape(0)) == n + 1 &&
                static_cast<index_t>(signs.shape(0)) == n,
            "Chain: consts must have shape (n + 1, 4, 4) and signs (n,) for n axes");
    try {
        return rb::Chain(consts.data(), axes.data(), signs.data(), n);
    } catch (const rb::RoboticsError& e) {
        throw nb::value_error(e.what());
    }
}

template <bool Modified>
rb::Chain dh_chain(In<double, -1> a, In<double, -1> d, In<double, -1> alpha, In<double, -1> offset,
                   In<double, 4, 4> base, In<double, 4, 4> tool) {
    const index_t n = static_cast<index_t>(a.shape(0));
    require(static_cast<index_t>(d.shape(0)) == n && static_cast<index_t>(alpha.shape(0)) == n &&
                static_cast<index_t>(offset.shape(0)) == n,
            "RobotChain DH: a, d, alpha and offset need one entry per link");
    try {
        return Modified ? rb::Chain::modified_dh(a.data(), d.data(), alpha.data(), offset.data(), n,
                                                 base.data(), tool.data())
                        : rb::Chain::standard_dh(a.data(), d.data(), alpha.data(), offset.data(), n,
                                                 base.data(), tool.data());
    } catch (const rb::RoboticsError& e) {
        throw nb::value_error(e.what());
    }
}

rb::Arm make_arm(const rb::Chain& chain, In<double, -1> lower, In<double, -1> upper,
                 In<double, 6> weights, bool proportional, double damping,
                 In<double, -1> configuration, In<std::int64_t, -1> columns) {
    rb::Arm arm;
    arm.chain = chain;
    arm.lower.assign(lower.data(), lower.data() + lower.shape(0));
    arm.upper.assign(upper.data(), upper.data() + upper.shape(0));
    for (std::size_t r = 0; r < 6; ++r) arm.weights[r] = weights.data()[r];
    arm.method = proportional ? rb::Damping::chan : rb::Damping::wampler;
    arm.damping = damping;
    arm.configuration.assign(configuration.data(), configuration.data() + configuration.shape(0));
    for (std::size_t j = 0; j < columns.shape(0); ++j)
        arm.columns.push_back(static_cast<index_t>(columns.data()[j]));
    try {
        arm.validate();
    } catch (const rb::RoboticsError& e) {
        throw nb::value_error(e.what());
    }
    return arm;
}

/// Arm.solve: refine starts (B, n) towards goals (B, 4, 4) into the given outputs.
void arm_solve(const rb::Arm& arm, Frames goals, In<double, -1, -1> start, double residual_tol,
               int max_iter, double tol, Out<double, -1, -1> q, Out<bool, -1> success,
               Out<std::int64_t, -1> evaluations, Out<double, -1> position, Out<double, -1> angle,
               int workers) {
    const index_t B = static_cast<index_t>(goals.shape(0));
    const index_t n = arm.joints(), robot = arm.robot_joints();
    require(static_cast<index_t>(start.shape(0)) == B && static_cast<index_t>(start.shape(1)) == n,
            "RobotArm.solve: start must have shape (B, n) for B goals and the arm's n joints");
    require(static_cast<index_t>(q.shape(0)) == B && static_cast<index_t>(q.shape(1)) == robot &&
                static_cast<index_t>(success.shape(0)) == B &&
                static_cast<index_t>(evaluations.shape(0)) == B &&
                static_cast<index_t>(position.shape(0)) == B &&
                static_cast<index_t>(angle.shape(0)) == B,
            "RobotArm.solve: outputs must have B rows (q: (B, robot joints))");
    const rb::SolveOptions options{residual_tol, max_iter, tol};
    const double* G = goals.data();
    const double* S = start.data();
    double* Q = q.data();
    bool* ok = success.data();
    std::int64_t* evals = evaluations.data();
    double* pos = position.data();
    double* ang = angle.data();
    nb::gil_scoped_release release;
    psom::parallel_slices(B, workers, [&](index_t lo, index_t hi) {
        rb::SolveWorkspace ws(n);
        for (index_t b = lo; b < hi; ++b) {
            const rb::SolveResult r =
                rb::solve(arm, G + 16 * b, S + n * b, options, ws, Q + robot * b);
            ok[b] = r.success;
            evals[b] = r.evaluations;
            pos[b] = r.position;
            ang[b] = r.angle;
        }
    });
}

rb::InverseKinematics make_ik(const psom::PreparedCompletion& completion, In<double, -1> metric,
                              const rb::Arm& arm, In<std::int64_t, -1> slots,
                              In<std::int64_t, -1> joints) {
    rb::PoseInputs pose;
    for (std::size_t i = 0; i < slots.shape(0); ++i)
        pose.slots.push_back(static_cast<index_t>(slots.data()[i]));
    for (std::size_t i = 0; i < joints.shape(0); ++i)
        pose.joints.push_back(static_cast<index_t>(joints.data()[i]));
    try {
        std::vector<double> p(metric.data(), metric.data() + metric.shape(0));
        return rb::InverseKinematics(completion, std::move(p), arm, std::move(pose));
    } catch (const rb::RoboticsError& e) {
        throw nb::value_error(e.what());
    }
}

/// The calling thread's workspace for single-threaded calls: kept across calls (and
/// fitted to each solver by InverseKinematics::fit), so a control loop's call allocates
/// nothing.
rb::IKWorkspace& thread_workspace() {
    thread_local rb::IKWorkspace ws;
    return ws;
}

/// The per-call request of RobotIK.run / run_one: q0 (B, robot joints) or None; bounds
/// (n, 2) in chain order or None (the arm's limits), checked to be finite with lo < hi inside
/// the arm's limits (a ValueError otherwise: psom.robotics then names the problem). The
/// bounds are copied into the calling thread's arrays (no allocation once they fit).
rb::IKRequest make_request(const rb::InverseKinematics& ik, index_t B, int attempts,
                           double separation, double jump, In<double, -1, -1> q0,
                           In<double, -1, 2> bounds) {
    const rb::Arm& arm = ik.arm();
    const index_t n = arm.joints(), robot = arm.robot_joints();
    require(attempts >= 1, "RobotIK: attempts must be >= 1");
    const bool warm = q0.is_valid();
    require(!warm || (static_cast<index_t>(q0.shape(0)) == B &&
                      static_cast<index_t>(q0.shape(1)) == robot),
            "RobotIK: q0 must have shape (B, robot joints), or be None");
    rb::IKRequest request;
    request.attempts = attempts;
    request.separation = separation;
    request.jump = jump;
    request.q0 = warm ? q0.data() : nullptr;
    if (warm) {
        const double* q = q0.data();
        for (index_t i = 0; i < B * robot; ++i)
            require(std::isfinite(q[i]), "RobotIK: q0 holds NaN or infinity");
    }
    if (bounds.is_valid()) {
        require(static_cast<index_t>(bounds.shape(0)) == n,
                "RobotIK: bounds must have shape (n, 2) for the arm's n joints, or be None");
        thread_local std::vector<double> lower, upper;
        lower.resize(static_cast<std::size_t>(n));
        upper.resize(static_cast<std::size_t>(n));
        const double* b = bounds.data();
        for (index_t j = 0; j < n; ++j) {
            const std::size_t u = static_cast<std::size_t>(j);
            // the slack of psom.robotics._joint_ranges; NaN fails every comparison
            require(arm.lower[u] - 1e-12 <= b[2 * j] && b[2 * j] < b[2 * j + 1] &&
                        b[2 * j + 1] <= arm.upper[u] + 1e-12,
                    "RobotIK: bounds row " + std::to_string(j) +
                        " must be finite with lo < hi inside the arm's limits");
            lower[u] = b[2 * j];
            upper[u] = b[2 * j + 1];
        }
        request.lower = lower.data();
        request.upper = upper.data();
    }
    return request;
}

/// RobotIK.run: complete and refine goals (B, 4, 4) or (4, 4) into out (B, row_width); the index of
/// the first goal that is not rigid to rigid_tol (nothing done then), else -1.
index_t ik_run(const rb::InverseKinematics& ik,
               nb::ndarray<const double, nb::numpy, nb::c_contig, nb::device::cpu> goals,
               double rigid_tol, double residual_tol, int max_iter, double tol,
               Out<double, -1, -1> out, int workers, In<double, -1, -1> q0,
               In<double, -1, 2> bounds, int attempts, double separation, double jump) {
    // (B, 4, 4), or one (4, 4) frame: a control loop's goal goes in without a reshape
    const bool one = goals.ndim() == 2 && goals.shape(0) == 4 && goals.shape(1) == 4;
    require(one || (goals.ndim() == 3 && goals.shape(1) == 4 && goals.shape(2) == 4),
            "RobotIK.run: goals must have shape (B, 4, 4) or (4, 4)");
    const index_t B = one ? 1 : static_cast<index_t>(goals.shape(0));
    require(static_cast<index_t>(out.shape(0)) == B &&
                static_cast<index_t>(out.shape(1)) == ik.row_width(),
            "RobotIK.run: out must have shape (B, row_width)");
    const rb::IKRequest request = make_request(ik, B, attempts, separation, jump, q0, bounds);
    const rb::SolveOptions options{residual_tol, max_iter, tol};
    const double* G = goals.data();
    double* O = out.data();
    nb::gil_scoped_release release;
    if (workers <= 1 || B < 2 * static_cast<index_t>(workers))  // one thread: parallel_slices' rule
        return ik.solve_batch(G, B, options, rigid_tol, O, thread_workspace(), request);
    return ik.solve_batch(G, B, options, rigid_tol, O, workers, request);
}

/// RobotIK.run_one: RobotIK.run for one goal frame (4, 4) into out (1, row_width), and the
/// answer's scalars as one tuple (position, angle, success, search steps + refinement
/// evaluations, fate code, seed status code (-1: not searched), attempts), or None if the
/// goal is not rigid to rigid_tol: a single target's result without reading them back one
/// by one in Python.
nb::object ik_run_one(const rb::InverseKinematics& ik,
                      nb::ndarray<const double, nb::numpy, nb::c_contig, nb::device::cpu> goal,
                      double rigid_tol, double residual_tol, int max_iter, double tol,
                      Out<double, -1, -1> out, In<double, -1, -1> q0, In<double, -1, 2> bounds,
                      int attempts, double separation, double jump) {
    require(goal.ndim() == 2 && goal.shape(0) == 4 && goal.shape(1) == 4,
            "RobotIK.run_one: goal must have shape (4, 4)");
    require(out.shape(0) == 1 && static_cast<index_t>(out.shape(1)) == ik.row_width(),
            "RobotIK.run_one: out must have shape (1, row_width)");
    const rb::IKRequest request = make_request(ik, 1, attempts, separation, jump, q0, bounds);
    const rb::SolveOptions options{residual_tol, max_iter, tol};
    const double* G = goal.data();
    double* O = out.data();
    index_t bad;
    {
        nb::gil_scoped_release release;
        bad = ik.solve_batch(G, 1, options, rigid_tol, O, thread_workspace(), request);
    }
    if (bad >= 0) return nb::none();
    const double* tail = O + ik.width() + ik.arm().robot_joints();
    return nb::make_tuple(tail[0], tail[1], tail[2] != 0.0,
                          static_cast<long>(tail[7]) + static_cast<long>(tail[3]),
                          static_cast<int>(tail[4]), static_cast<int>(tail[6]),
                          static_cast<int>(tail[5]));
}

/// RobotIK.follow: a path of goals (B, 4, 4), each warm-started from the last successful
/// answer before it (the first from q_start (1, robot joints), or the PSOM if None), bounds as
/// for RobotIK.run, on the calling thread; the index of the first non-rigid goal (nothing done then), else -1.
index_t ik_follow(const rb::InverseKinematics& ik, Frames goals, double rigid_tol,
                  double residual_tol, int max_iter, double tol, Out<double, -1, -1> out,
                  In<double, -1, -1> q_start, In<double, -1, 2> bounds, int attempts,
                  double separation, double jump) {
    const index_t B = static_cast<index_t>(goals.shape(0));
    require(static_cast<index_t>(out.shape(0)) == B &&
                static_cast<index_t>(out.shape(1)) == ik.row_width(),
            "RobotIK.follow: out must have shape (B, row_width)");
    const rb::IKRequest request = make_request(ik, 1, attempts, separation, jump, q_start, bounds);
    const rb::SolveOptions options{residual_tol, max_iter, tol};
    const double* G = goals.data();
    double* O = out.data();
    nb::gil_scoped_release release;
    return ik.follow(G, B, options, rigid_tol, O, thread_workspace(), rb::IKRequest(request),
                     request.q0);
}

/// RobotIK.run_all: every distinct solution (RobotIK::solve_all) of goals (B, 4, 4) into
/// solutions (B, capacity, robot joints) and counts (B,), over threads; q0 (B, robot joints)
/// or None orders them. Returns -1 or the first non-rigid goal (nothing done then).
index_t ik_run_all(const rb::InverseKinematics& ik, Frames goals, double rigid_tol,
                   double residual_tol, int max_iter, double tol,
                   nb::ndarray<double, nb::numpy, nb::c_contig, nb::device::cpu, nb::ndim<3>> solutions,
                   Out<std::int64_t, -1> counts, double distinct, int workers,
                   In<double, -1, -1> q0, In<double, -1, 2> bounds, int attempts,
                   double separation) {
    const index_t B = static_cast<index_t>(goals.shape(0)), robot = ik.arm().robot_joints();
    require(static_cast<index_t>(solutions.shape(0)) == B &&
                static_cast<index_t>(solutions.shape(2)) == robot &&
                static_cast<index_t>(counts.shape(0)) == B,
            "RobotIK.run_all: solutions (B, capacity, robot joints) and counts (B,)");
    const index_t capacity = static_cast<index_t>(solutions.shape(1));
    const rb::IKRequest request = make_request(ik, B, attempts, separation, 0.0, q0, bounds);
    const rb::SolveOptions options{residual_tol, max_iter, tol};
    const double* G = goals.data();
    double* S = solutions.data();
    std::int64_t* C = counts.data();
    nb::gil_scoped_release release;
    const index_t bad = rb::first_non_rigid(G, B, rigid_tol);
    if (bad >= 0) return bad;
    psom::parallel_slices(B, workers, [&](index_t lo, index_t hi) {
        rb::IKWorkspace ws;
        ik.fit(ws, request.attempts);
        std::vector<double> row(static_cast<std::size_t>(ik.width()));
        rb::IKRequest one = request;
        for (index_t b = lo; b < hi; ++b) {
            if (request.q0 != nullptr) one.q0 = request.q0 + robot * b;
            C[b] = ik.solve_all(G + 16 * b, options, ws, row.data(), S + b * capacity * robot,
                                capacity, distinct, one);
        }
    });
    return -1;
}

void ik_seeds(rb::InverseKinematics& ik, In<double, -1, -1> features, In<double, -1, -1> joints,
              bool first) {
    const index_t count = static_cast<index_t>(features.shape(0));
    require(static_cast<index_t>(features.shape(1)) == static_cast<index_t>(ik.pose().slots.size()) &&
                static_cast<index_t>(joints.shape(0)) == count &&
                static_cast<index_t>(joints.shape(1)) == ik.arm().joints(),
            "RobotIK.seeds: features (count, pose components) and joints (count, n)");
    try {
        ik.seeds(features.data(), joints.data(), count, first);
    } catch (const rb::RoboticsError& e) {
        throw nb::value_error(e.what());
    }
}

}  // namespace

void bind_robotics(nb::module_& m) {
    nb::class_<rb::Chain>(m, "RobotChain",
                          "A serial revolute chain T(q) = C_0 R_0(s_0 q_0) C_1 ... C_n "
                          "(psom/robotics.hpp).")
        .def(nb::new_(&make_chain), nb::arg("consts"), nb::arg("axes"), nb::arg("signs"))
        .def_prop_ro("n", &rb::Chain::size)
        .def_static("standard_dh", &dh_chain<false>, nb::arg("a"), nb::arg("d"), nb::arg("alpha"),
                    nb::arg("offset"), nb::arg("base"), nb::arg("tool"),
                    "The chain of standard DH links Rz(q + offset) Tz(d) Tx(a) Rx(alpha).")
        .def_static("modified_dh", &dh_chain<true>, nb::arg("a"), nb::arg("d"), nb::arg("alpha"),
                    nb::arg("offset"), nb::arg("base"), nb::arg("tool"),
                    "The chain of modified DH links Rx(alpha) Tx(a) Rz(q + offset) Tz(d).")
        .def(
            "forward",
            [](const rb::Chain& chain, In<double, -1> q) {
                const index_t n = chain.size();
                require(static_cast<index_t>(q.shape(0)) == n,
                        "RobotChain.forward: q must have shape (n,)");
                double* T = new double[16];
                double* J = new double[static_cast<std::size_t>(6 * n)];
                chain.forward(q.data(), T, J);
                nb::capsule own_T(T, [](void* p) noexcept { delete[] static_cast<double*>(p); });
                nb::capsule own_J(J, [](void* p) noexcept { delete[] static_cast<double*>(p); });
                return nb::make_tuple(
                    nb::ndarray<nb::numpy, double, nb::ndim<2>>(T, {4, 4}, own_T),
                    nb::ndarray<nb::numpy, double, nb::ndim<2>>(
                        J, {6, static_cast<std::size_t>(n)}, own_J));
            },
            nb::arg("q"), "The tool frame (4, 4) at q and the base-frame Jacobian (6, n).")
        .def(
            "frame_errors",
            [](const rb::Chain& chain, Frames goals, In<double, -1, -1> q, Out<double, -1> position,
               Out<double, -1> angle) {
                const index_t B = static_cast<index_t>(goals.shape(0)), n = chain.size();
                require(static_cast<index_t>(q.shape(0)) == B &&
                            static_cast<index_t>(q.shape(1)) == n &&
                            static_cast<index_t>(position.shape(0)) == B &&
                            static_cast<index_t>(angle.shape(0)) == B,
                        "RobotChain.frame_errors: q (B, n), position and angle (B,)");
                const double* G = goals.data();
                const double* Q = q.data();
                double* pos = position.data();
                double* ang = angle.data();
                nb::gil_scoped_release release;
                double T[16];
                for (index_t b = 0; b < B; ++b) {
                    chain.forward(Q + n * b, T);
                    const rb::FrameError e = rb::frame_error(T, G + 16 * b);
                    pos[b] = e.position;
                    ang[b] = e.angle;
                }
            },
            nb::arg("goals"), nb::arg("q"), nb::arg("position").noconvert(),
            nb::arg("angle").noconvert(),
            "Position distance and rotation angle between the frames at q (B, n) and goals.");

    nb::class_<rb::Arm>(m, "RobotArm",
                        "A chain with limits, error weights, damping and its place in the "
                        "whole robot's configuration (psom/robotics.hpp).")
        .def(nb::new_(&make_arm), nb::arg("chain"), nb::arg("lower"), nb::arg("upper"),
             nb::arg("weights"), nb::arg("proportional"), nb::arg("damping"),
             nb::arg("configuration"), nb::arg("columns"))
        .def_prop_ro("n", &rb::Arm::joints)
        .def_prop_ro("robot_joints", &rb::Arm::robot_joints)
        // outputs .noconvert(): a converted copy would take the answers and be dropped
        .def("solve", &arm_solve, nb::arg("goals"), nb::arg("start"), nb::arg("residual_tol"),
             nb::arg("max_iter"), nb::arg("tol"), nb::arg("q").noconvert(),
             nb::arg("success").noconvert(), nb::arg("evaluations").noconvert(),
             nb::arg("position").noconvert(), nb::arg("angle").noconvert(),
             nb::arg("workers") = 1,
             "The exact refinement of starts (B, n) towards goals (B, 4, 4) into the outputs.");

    nb::class_<rb::InverseKinematics>(m, "RobotIK",
                                      "PSOM completion of goal frames, then the exact refinement "
                                      "(psom::robotics::InverseKinematics).")
        .def(nb::new_(&make_ik), nb::arg("completion"), nb::arg("metric"), nb::arg("arm"),
             nb::arg("slots"), nb::arg("joints"))
        .def_prop_ro("width", &rb::InverseKinematics::width)
        .def_prop_ro("row_width", &rb::InverseKinematics::row_width)
        .def_prop_ro("seed_count", &rb::InverseKinematics::seed_count)
        .def("seeds", &ik_seeds, nb::arg("features"), nb::arg("joints"),
             nb::arg("first") = false,
             "The fallback's seeds: configurations (count, n) in chain order and their pose "
             "components (count, 3 or 9); first: tried before the PSOM.")
        .def("run", &ik_run, nb::arg("goals"), nb::arg("rigid_tol"), nb::arg("residual_tol"),
             nb::arg("max_iter"), nb::arg("tol"), nb::arg("out").noconvert(),
             nb::arg("workers") = 1, nb::arg("q0").none() = nb::none(),
             nb::arg("bounds").none() = nb::none(),
             nb::arg("attempts") = rb::DEFAULT_ATTEMPTS,
             nb::arg("separation") = rb::DEFAULT_SEPARATION, nb::arg("jump") = rb::DEFAULT_JUMP)
        .def("follow", &ik_follow, nb::arg("goals"), nb::arg("rigid_tol"),
             nb::arg("residual_tol"), nb::arg("max_iter"), nb::arg("tol"),
             nb::arg("out").noconvert(), nb::arg("q_start").none() = nb::none(),
             nb::arg("bounds").none() = nb::none(), nb::arg("attempts") = rb::DEFAULT_ATTEMPTS,
             nb::arg("separation") = rb::DEFAULT_SEPARATION, nb::arg("jump") = rb::DEFAULT_JUMP)
        .def("run_all", &ik_run_all, nb::arg("goals"), nb::arg("rigid_tol"),
             nb::arg("residual_tol"), nb::arg("max_iter"), nb::arg("tol"),
             nb::arg("solutions").noconvert(), nb::arg("counts").noconvert(),
             nb::arg("distinct"), nb::arg("workers") = 1, nb::arg("q0").none() = nb::none(),
             nb::arg("bounds").none() = nb::none(), nb::arg("attempts") = rb::DEFAULT_ATTEMPTS,
             nb::arg("separation") = rb::DEFAULT_SEPARATION)
        .def("run_one", &ik_run_one, nb::arg("goal"), nb::arg("rigid_tol"),
             nb::arg("residual_tol"), nb::arg("max_iter"), nb::arg("tol"),
             nb::arg("out").noconvert(), nb::arg("q0").none() = nb::none(),
             nb::arg("bounds").none() = nb::none(),
             nb::arg("attempts") = rb::DEFAULT_ATTEMPTS,
             nb::arg("separation") = rb::DEFAULT_SEPARATION, nb::arg("jump") = rb::DEFAULT_JUMP);

    m.def(
        "robotics_first_non_rigid",
        [](Frames frames, double tol) {
            const double* A = frames.data();
            const index_t B = static_cast<index_t>(frames.shape(0));
            nb::gil_scoped_release release;
            return rb::first_non_rigid(A, B, tol);
        },
        nb::arg("frames"), nb::arg("tol"),
        "Index of the first transform (B, 4, 4) that is not rigid to tol, or -1.");
}
