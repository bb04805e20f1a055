// psom/robotics.hpp: exact inverse kinematics of a serial revolute chain, refined from a
// PSOM's answer. Header-only C++17, no Python, no allocation per target.
//
// A chain (`Chain`) is a sequence of constant rigid transforms between joint rotations:
//     T(q) = C_0 R_0(s_0 q_0) C_1 R_1(s_1 q_1) ... C_n,
// R_i a rotation about the x, y or z axis of its frame, s_i = -1 for a flipped joint. Every
// Robotics Toolbox ETS of revolute joints (fixed joints frozen into the constants) has this
// form; `Chain::standard_dh` / `Chain::modified_dh` build it from DH tables.
//
// `solve` is the Levenberg-Marquardt iteration of the toolbox's `ETS.ik_LM` (the same
// error vector, the damping rules "chan" and "wampler", the same whole-turn wrapping into
// the limits) from one start; `InverseKinematics` completes goal frames with a PSOM
// (psom::PreparedCompletion, completion.hpp) and refines each answer: psom.robotics.ik
// without Python. The operation order is that of psom's former numba kernels (the same
// bits) and of ik_LM's iteration (the same steps, to rounding).
#ifndef PSOM_ROBOTICS_HPP
#define PSOM_ROBOTICS_HPP

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <limits>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "completion.hpp"
#include "errors.hpp"
#include "linalg.hpp"
#include "threads.hpp"

namespace psom {
namespace robotics {

/// Below this norm of the rotation error's skew part the angle-axis formula is
/// ill-conditioned; the toolbox switches there too (to an eigen-decomposition).
constexpr double SKEW_SMALL = 1e-6;

/// A whole turn (2 pi, the double nearest; M_PI is not standard C++).
constexpr double TURN = 6.283185307179586;

/// A chain, arm or pairing that does not fit together (a psom::Error: what() names the
/// offending part).
class RoboticsError : public Error {
public:
    explicit RoboticsError(const std::string& what) : Error(what) {}
};

/// A rigid transform, row-major 4 x 4.
using Transform = std::array<double, 16>;

namespace detail {

inline double& at(double* T, int r, int c) { return T[4 * r + c]; }
inline double at(const double* T, int r, int c) { return T[4 * r + c]; }

/// T := T C for rigid transforms (the bottom row stays [0 0 0 1]).
inline void times(double* T, const double* C) {
    double s[12];
    for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 4; ++c)
            s[4 * r + c] = at(T, r, 0) * at(C, 0, c) + at(T, r, 1) * at(C, 1, c) +
                           at(T, r, 2) * at(C, 2, c);
        s[4 * r + 3] += at(T, r, 3);
    }
    for (int i = 0; i < 12; ++i) T[i] = s[i];
}

/// T := T R_axis(angle): two of T's rotation columns turn in their plane.
inline void rotate(double* T, int axis, double angle) {
    const int a = axis == 0 ? 1 : (axis == 1 ? 2 : 0);
    const int b = axis == 0 ? 2 : (axis == 1 ? 0 : 1);
    const double c = std::cos(angle), s = std::sin(angle);
    for (int r = 0; r < 3; ++r) {
        const double ta = at(T, r, a), tb = at(T, r, b);
        at(T, r, a) = c * ta + s * tb;
        at(T, r, b) = c * tb - s * ta;
    }
}

inline Transform identity() {
    return {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
}

inline Transform product(const Transform& A, const Transform& B) {
    Transform out{};
    for (int r = 0; r < 4; ++r)
        for (int c = 0; c < 4; ++c) {
            double acc = 0.0;
            for (int k = 0; k < 4; ++k) acc += A[4 * r + k] * B[4 * k + c];
            out[4 * r + c] = acc;
        }
    return out;
}

inline Transform elementary(int kind, double value) {
    // kind 0..2: rotation about x, y, z; 3..5: translation along x, y, z
    Transform T = identity();
    if (kind < 3) {
        rotate(T.data(), kind, value);
    } else {
        T[4 * (kind - 3) + 3] = value;
    }
    return T;
}

}  // namespace detail

/// The toolbox's error vector of frame T against goal G (both 4 x 4 row-major): the
/// position difference G_p - T_p and the angle-axis vector of G_R T_R^T.
inline void error_vector(const double* T, const double* G, double* e) {
    using detail::at;
    double R[3][3];
    for (int r = 0; r < 3; ++r) {
        e[r] = at(G, r, 3) - at(T, r, 3);
        for (int c = 0; c < 3; ++c)
            R[r][c] = at(G, r, 0) * at(T, c, 0) + at(G, r, 1) * at(T, c, 1) +
                      at(G, r, 2) * at(T, c, 2);
    }
    const double lx = R[2][1] - R[1][2], ly = R[0][2] - R[2][0], lz = R[1][0] - R[0][1];
    const double norm = std::sqrt(lx * lx + ly * ly + lz * lz);
    const double trace = R[0][0] + R[1][1] + R[2][2];
    if (norm >= SKEW_SMALL) {
        const double scale = std::atan2(norm, trace - 1.0) / norm;
        e[3] = scale * lx;
        e[4] = scale * ly;
        e[5] = scale * lz;
    } else if (trace > 0.0) {
        // near the identity the angle-axis vector is half the skew part
        e[3] = 0.5 * lx;
        e[4] = 0.5 * ly;
        e[5] = 0.5 * lz;
    } else {
        // near a half turn: the axis is the longest column of R + I
        double best = -1.0;
        int col = 0;
        for (int c = 0; c < 3; ++c) {
            const double x = R[0][c] + (c == 0), y = R[1][c] + (c == 1), z = R[2][c] + (c == 2);
            const double length = x * x + y * y + z * z;
            if (length > best) {
                best = length;
                col = c;
            }
        }
        const double scale = std::atan2(norm, trace - 1.0) / std::sqrt(best);
        for (int r = 0; r < 3; ++r) e[3 + r] = scale * (R[r][col] + (r == col));
    }
}

/// Position distance and rotation angle between frames T and G (as psom.robotics
/// reports a result's errors).
struct FrameError {
    double position;
    double angle;
};

inline FrameError frame_error(const double* T, const double* G) {
    using detail::at;
    const double dx = at(T, 0, 3) - at(G, 0, 3), dy = at(T, 1, 3) - at(G, 1, 3),
                 dz = at(T, 2, 3) - at(G, 2, 3);
    double R[3][3];
    for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c)
            R[r][c] = at(G, 0, r) * at(T, 0, c) + at(G, 1, r) * at(T, 1, c) +
                      at(G, 2, r) * at(T, 2, c);
    const double sx = R[2][1] - R[1][2], sy = R[0][2] - R[2][0], sz = R[1][0] - R[0][1];
    // atan2 of sine and cosine stays accurate for small angles, where acos does not
    const double angle = std::atan2(0.5 * std::sqrt(sx * sx + sy * sy + sz * sz),
                                    0.5 * (R[0][0] + R[1][1] + R[2][2] - 1.0));
    return {std::sqrt(dx * dx + dy * dy + dz * dz), angle};
}

/// True if the transform (4 x 4 row-major) is finite, with |R^T R - I| and
/// |bottom row - [0 0 0 1]| at most `tol` element-wise and det R >= 0.
inline bool rigid(const double* A, double tol) {
    using detail::at;
    for (int i = 0; i < 16; ++i)
        if (!std::isfinite(A[i])) return false;
    for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) {
            const double dot =
                at(A, 0, r) * at(A, 0, c) + at(A, 1, r) * at(A, 1, c) + at(A, 2, r) * at(A, 2, c);
            if (std::abs(dot - (r == c)) > tol) return false;
        }
    for (int c = 0; c < 4; ++c)
        if (std::abs(at(A, 3, c) - (c == 3)) > tol) return false;
    const double det = at(A, 0, 0) * (at(A, 1, 1) * at(A, 2, 2) - at(A, 1, 2) * at(A, 2, 1)) -
                       at(A, 0, 1) * (at(A, 1, 0) * at(A, 2, 2) - at(A, 1, 2) * at(A, 2, 0)) +
                       at(A, 0, 2) * (at(A, 1, 0) * at(A, 2, 1) - at(A, 1, 1) * at(A, 2, 0));
    return det >= 0.0;
}

/// Index of the first of `count` transforms (contiguous, 16 doubles each) that is not
/// rigid to `tol`, or -1 if all are.
inline index_t first_non_rigid(const double* A, index_t count, double tol) {
    for (index_t b = 0; b < count; ++b)
        if (!rigid(A + 16 * b, tol)) return b;
    return -1;
}

/// A serial revolute chain T(q) = C_0 R_0(s_0 q_0) C_1 ... C_n (see the file comment).
class Chain {
public:
    Chain() : consts_{detail::identity()} {}

    /// From n + 1 constant transforms (row-major 4 x 4 each, contiguous), n axis codes
    /// (0, 1, 2 for x, y, z) and n signs (+1 or -1). Throws RoboticsError for a
    /// code or sign out of range or a non-finite constant.
    Chain(const double* consts, const std::int64_t* axes, const double* signs, index_t n) {
        if (n < 0) throw RoboticsError("Chain: the number of joints must be >= 0");
        consts_.resize(static_cast<std::size_t>(n + 1));
        for (index_t i = 0; i <= n; ++i)
            for (int k = 0; k < 16; ++k) {
                const double v = consts[16 * i + k];
                if (!std::isfinite(v))
                    throw RoboticsError("Chain: constant transform " + std::to_string(i) +
                                        " holds NaN or infinity");
                consts_[static_cast<std::size_t>(i)][static_cast<std::size_t>(k)] = v;
            }
        for (index_t i = 0; i < n; ++i) {
            if (axes[i] < 0 || axes[i] > 2)
                throw RoboticsError("Chain: axis code of joint " + std::to_string(i) +
                                    " must be 0, 1 or 2 (x, y, z), got " +
                                            std::to_string(axes[i]));
            if (signs[i] != 1.0 && signs[i] != -1.0)
                throw RoboticsError("Chain: sign of joint " + std::to_string(i) +
                                    " must be +1 or -1");
            axes_.push_back(static_cast<int>(axes[i]));
            signs_.push_back(signs[i]);
        }
    }

    /// Standard DH (the toolbox's RevoluteDH): link i is Rz(q_i + offset_i) Tz(d_i)
    /// Tx(a_i) Rx(alpha_i); `base` and `tool` (row-major 4 x 4, or null for the identity)
    /// go before and after.
    static Chain standard_dh(const double* a, const double* d, const double* alpha,
                             const double* offset, index_t n, const double* base = nullptr,
                             const double* tool = nullptr) {
        return from_links(
            n, base, tool,
            [&](index_t i, const Transform& C) {
                return detail::product(C, detail::elementary(2, offset[i]));
            },
            [&](index_t i) {
                return detail::product(
                    detail::product(detail::elementary(5, d[i]), detail::elementary(3, a[i])),
                    detail::elementary(0, alpha[i]));
            });
    }

    /// Modified DH (the toolbox's RevoluteMDH): link i is Rx(alpha_i) Tx(a_i)
    /// Rz(q_i + offset_i) Tz(d_i).
    static Chain modified_dh(const double* a, const double* d, const double* alpha,
                             const double* offset, index_t n, const double* base = nullptr,
                             const double* tool = nullptr) {
        return from_links(
            n, base, tool,
            [&](index_t i, const Transform& C) {
                Transform T = detail::product(C, detail::elementary(0, alpha[i]));
                T = detail::product(T, detail::elementary(3, a[i]));
                return detail::product(T, detail::elementary(2, offset[i]));
            },
            [&](index_t i) { return detail::elementary(5, d[i]); });
    }

    index_t size() const { return static_cast<index_t>(axes_.size()); }
    const Transform& constant(index_t i) const { return consts_[static_cast<std::size_t>(i)]; }
    int axis(index_t i) const { return axes_[static_cast<std::size_t>(i)]; }
    double sign(index_t i) const { return signs_[static_cast<std::size_t>(i)]; }

    /// The tool frame T (16, row-major) at q (n).
    void forward(const double* q, double* T) const {
        const Transform& C0 = consts_[0];
        for (int k = 0; k < 16; ++k) T[k] = C0[static_cast<std::size_t>(k)];
        for (std::size_t i = 0; i < axes_.size(); ++i) {
            detail::rotate(T, axes_[i], signs_[i] * q[i]);
            detail::times(T, consts_[i + 1].data());
        }
    }

    /// The tool frame T (16) at q and the base-frame Jacobian J (6 x n, row-major,
    /// rows: d position, then angular velocity).
    void forward(const double* q, double* T, double* J) const {
        const index_t n = size();
        const Transform& C0 = consts_[0];
        for (int k = 0; k < 16; ++k) T[k] = C0[static_cast<std::size_t>(k)];
        for (index_t i = 0; i < n; ++i) {
            const std::size_t u = static_cast<std::size_t>(i);
            // joint i turns about its frame's axis: keep axis and origin, cross them below
            for (int r = 0; r < 3; ++r) {
                J[(3 + r) * n + i] = signs_[u] * detail::at(T, r, axes_[u]);
                J[r * n + i] = detail::at(T, r, 3);
            }
            detail::rotate(T, axes_[u], signs_[u] * q[i]);
            detail::times(T, consts_[u + 1].data());
        }
        for (index_t i = 0; i < n; ++i) {
            const double dx = T[3] - J[i], dy = T[7] - J[n + i], dz = T[11] - J[2 * n + i];
            const double wx = J[3 * n + i], wy = J[4 * n + i], wz = J[5 * n + i];
            J[i] = wy * dz - wz * dy;
            J[n + i] = wz * dx - wx * dz;
            J[2 * n + i] = wx * dy - wy * dx;
        }
    }

private:
    /// n revolute z joints (sign +1) with the DH link transforms in their order:
    /// ``before(i, C)`` is C times what precedes joint i's rotation (C_i, stored),
    /// ``after(i)`` what follows it (the start of C_{i+1}); `base` and `tool` (or null)
    /// go before and after the chain.
    template <class Before, class After>
    static Chain from_links(index_t n, const double* base, const double* tool, Before before,
                            After after) {
        std::vector<double> consts(static_cast<std::size_t>(16 * (n + 1)));
        std::vector<std::int64_t> axes(static_cast<std::size_t>(n), 2);
        std::vector<double> signs(static_cast<std::size_t>(n), 1.0);
        Transform C = base ? copy(base) : detail::identity();
        for (index_t i = 0; i < n; ++i) {
            C = before(i, C);
            store(C, consts.data() + 16 * i);
            C = after(i);
        }
        if (tool) C = detail::product(C, copy(tool));
        store(C, consts.data() + 16 * n);
        return Chain(consts.data(), axes.data(), signs.data(), n);
    }

    static Transform copy(const double* T) {
        Transform out{};
        for (int k = 0; k < 16; ++k) out[static_cast<std::size_t>(k)] = T[k];
        return out;
    }
    static void store(const Transform& T, double* out) {
        for (int k = 0; k < 16; ++k) out[k] = T[static_cast<std::size_t>(k)];
    }

    std::vector<Transform> consts_;
    std::vector<int> axes_;
    std::vector<double> signs_;
};

/// Move revolute angles outside their limits by whole turns where that brings them inside
/// (the pose is unchanged).
inline void wrap(double* q, const double* lower, const double* upper, index_t n) {
    const double turn = TURN;
    for (index_t j = 0; j < n; ++j) {
        double angle = q[j];
        if (angle < lower[j])
            angle += turn * std::ceil((lower[j] - angle) / turn);
        else if (angle > upper[j])
            angle -= turn * std::ceil((angle - upper[j]) / turn);
        if (lower[j] <= angle && angle <= upper[j]) q[j] = angle;
    }
}

/// The damping rule of the refinement (the toolbox's ik_LM `method`).
///
/// "chan" on a redundant arm (more chain joints than weighted error rows, m) takes the same
/// step in the row space: (J^T W J + lambda I)^-1 J^T W e = J^T S (S J J^T S + lambda I)^-1 S e
/// (S = W^1/2 over the m weighted rows, the push-through identity). The n x n form is singular
/// along the arm's self-motion as lambda = k E vanishes, so its steps amplify rounding there
/// (NaN or a jump, measured on a 7-joint Panda at tol 1e-9); the m x m form stays as well
/// conditioned as J's rows, and its step is the least-norm one (no motion along the self-
/// motion). Measured on 108 starts near the targets that a 7-joint LBR's workspace missed
/// (elbow nearly straight, q3 ~ 0): "wampler" with k = 1e-4 solved 1, row-space "chan" 91
/// (constant damping converges only linearly where J's smallest singular value^2 ~ k).
enum class Damping {
    chan,     ///< lambda = k E: vanishes at the solution (row space on a redundant arm)
    wampler,  ///< lambda = k: constant
};

/// A robot arm as the refinement sees it: the chain of the joints it moves, their limits,
/// the error weights and damping, and where the chain's joints sit in the whole robot's
/// configuration (the other joints fixed at `configuration`'s values).
struct Arm {
    Chain chain;
    std::vector<double> lower, upper;            ///< limits of the chain joints (n each)
    std::array<double, 6> weights{{1, 1, 1, 1, 1, 1}};  ///< of e (position, rotation)
    Damping method = Damping::chan;
    double damping = 1.0;                         ///< ik_LM's k
    std::vector<double> configuration;            ///< a whole-robot configuration template
    std::vector<index_t> columns;                 ///< robot joint of each chain joint

    Arm() = default;
    /// An arm whose configuration is the chain's own joints (no fixed joints), limits
    /// [lower, upper] (n each; null: unbounded).
    explicit Arm(Chain c, const double* lo = nullptr, const double* hi = nullptr)
        : chain(std::move(c)) {
        const index_t n = chain.size();
        for (index_t j = 0; j < n; ++j) {
            lower.push_back(lo ? lo[j] : -std::numeric_limits<double>::infinity());
            upper.push_back(hi ? hi[j] : std::numeric_limits<double>::infinity());
            configuration.push_back(0.0);
            columns.push_back(j);
        }
    }

    index_t joints() const { return chain.size(); }
    index_t robot_joints() const { return static_cast<index_t>(configuration.size()); }

    /// Throws RoboticsError unless the sizes agree, lower <= upper, the weights
    /// are finite and >= 0 and the damping finite and >= 0.
    void validate() const {
        const std::size_t n = static_cast<std::size_t>(chain.size());
        if (lower.size() != n || upper.size() != n || columns.size() != n)
            throw RoboticsError("Arm: lower, upper and columns need one entry per "
                                "chain joint (" + std::to_string(n) + ")");
        for (std::size_t j = 0; j < n; ++j) {
            if (std::isnan(lower[j]) || std::isnan(upper[j]) || lower[j] > upper[j])
                throw RoboticsError("Arm: limits of chain joint " + std::to_string(j) +
                                    " need lower <= upper");
            if (columns[j] < 0 || columns[j] >= robot_joints())
                throw RoboticsError("Arm: column of chain joint " + std::to_string(j) +
                                    " outside the configuration");
        }
        for (double w : weights)
            if (!(std::isfinite(w) && w >= 0.0))
                throw RoboticsError("Arm: weights must be finite and >= 0");
        if (!(std::isfinite(damping) && damping >= 0.0))
            throw RoboticsError("Arm: damping must be finite and >= 0");
    }
};

/// Stopping rules of the refinement.
struct SolveOptions {
    double residual_tol = 0.125e-18;  ///< stop when E = 1/2 e^T W e falls below this
    int max_iter = 100;               ///< evaluations of E (0: the start's errors only)
    double tol = 1e-9;                ///< success: position (and rotation) error <= tol

    /// The residual threshold psom.robotics uses for a tolerance: |e| <= tol / 2 leaves
    /// room for rounding in the check after the search.
    static SolveOptions for_tolerance(double tol, int max_iter = 100) {
        return {0.125 * tol * tol, max_iter, tol};
    }
};

/// Iterations over which a refinement whose residual has stopped changing is declared
/// stalled, and the relative change of E below which it counts as unchanged. ik_LM accepts
/// every step, so E may rise as well as fall; only a plateau (|E - E_window_ago| below the
/// fraction of E_window_ago) is taken as a stationary point, a local minimum of the error
/// above the threshold (an out-of-reach goal). Reaching residual_tol (~1e-19) from such a
/// plateau would take far more than max_iter iterations at that rate. Measured on a UR5 with
/// pose goals three times its reach: E creeps along a flat valley by 1e-6 relative per
/// iteration for hundreds of iterations (so a 1e-9 plateau test never fired), while a
/// converging refinement's E falls by orders of magnitude per step.
constexpr int STALL_WINDOW = 8;
constexpr double STALL_CHANGE = 1e-3;

/// One refinement's outcome.
struct SolveResult {
    bool success = false;   ///< the answer's errors within tol (it lies inside the limits)
    bool solved = false;    ///< E fell below residual_tol with the answer inside the limits
    bool stalled = false;   ///< ended on a plateau of E above residual_tol (a local minimum)
    bool outside = false;   ///< E fell below residual_tol, but only outside the limits
    int evaluations = 0;    ///< error evaluations
    double position = 0.0;  ///< position error of the answer
    double angle = 0.0;     ///< rotation angle of the answer's error
};

/// Work arrays of `solve` for a chain of n joints: allocated once (per thread), reused
/// for every target.
class SolveWorkspace {
public:
    SolveWorkspace() = default;
    explicit SolveWorkspace(index_t n) { reserve(n); }
    void reserve(index_t n) {
        if (n <= n_) return;
        n_ = n;
        const std::size_t s = static_cast<std::size_t>(n);
        J_.assign(6 * s, 0.0);
        A_.assign(s * s, 0.0);
        g_.assign(s, 0.0);
        q_.assign(s, 0.0);
        answer_.assign(s, 0.0);
        trial_.assign(s, 0.0);
        held_.assign(s, 0);
    }
    index_t capacity() const { return n_; }

private:
    friend SolveResult solve(const Arm&, const double*, const double*, const SolveOptions&,
                             SolveWorkspace&, double*, const double*, const double*);
    index_t n_ = 0;
    std::vector<double> J_, A_, g_, q_, answer_, trial_;
    std::vector<unsigned char> held_;
};

/// Refine `start` (the arm's n chain joints) towards the goal frame `goal` (4 x 4
/// row-major) and write the whole-robot answer `q_robot` (arm.robot_joints()).
///
/// From the start clipped to the limits: up to max_iter evaluations of
/// E = 1/2 e^T W e; E < residual_tol ends the search, which is solved if the answer,
/// wrapped by whole turns, lies inside the limits (else `outside`); otherwise a step
/// q += (J^T W J + lambda I)^-1 J^T W e, lambda = damping E ("chan") or damping
/// ("wampler"); "chan" on a redundant arm takes it in the row space, holding joints the step
/// would carry past their limits (see Damping and the step below), so its iterates stay
/// inside the limits. A step that is not finite, or a singular damped matrix, ends the search
/// unsolved; so does a plateau of E (`stalled`, see STALL_WINDOW). q_robot is the
/// configuration template with the chain joints set to the refined answer where solved,
/// else to the iterate of least E that lies inside the limits (wrapped; at worst the
/// clipped start): the nearest the search came without leaving them. The errors are the
/// answer's. ``lower`` / ``upper`` (n each, or null: the arm's) replace the arm's limits for
/// this call. `ws` must have capacity >= n (the arm's joints); nothing is allocated.
inline SolveResult solve(const Arm& arm, const double* goal, const double* start,
                         const SolveOptions& options, SolveWorkspace& ws, double* q_robot,
                         const double* lower = nullptr, const double* upper = nullptr) {
    const index_t n = arm.chain.size();
    if (lower == nullptr) lower = arm.lower.data();
    if (upper == nullptr) upper = arm.upper.data();
    const double* W = arm.weights.data();
    double* J = ws.J_.data();
    double* A = ws.A_.data();
    double* g = ws.g_.data();
    double* q = ws.q_.data();
    double* answer = ws.answer_.data();
    double* trial = ws.trial_.data();
    unsigned char* held = ws.held_.data();
    double T[16], e[6];
    double history[STALL_WINDOW];
    SolveResult result;
    for (index_t j = 0; j < n; ++j) {
        answer[j] = std::min(std::max(start[j], lower[j]), upper[j]);
        q[j] = answer[j];
    }
    double best = std::numeric_limits<double>::infinity();  // E of `answer` (unsolved case)
    const bool proportional = arm.method == Damping::chan;
    // the weighted error rows and their square-root weights (the row-space step's S)
    int rows[6];
    double root[6];
    int m = 0;
    for (int r = 0; r < 6; ++r)
        if (W[r] > 0.0) {
            rows[m] = r;
            root[m++] = std::sqrt(W[r]);
        }
    const bool row_space = proportional && n > m;
    for (int it = 1; it <= options.max_iter; ++it) {
        arm.chain.forward(q, T, J);
        error_vector(T, goal, e);
        double E = 0.0;
        for (int r = 0; r < 6; ++r) E += 0.5 * W[r] * e[r] * e[r];
        result.evaluations = it;
        if (E < options.residual_tol) {
            wrap(q, lower, upper, n);
            result.solved = true;
            for (index_t j = 0; j < n; ++j)
                result.solved = result.solved && lower[j] <= q[j] && q[j] <= upper[j];
            result.outside = !result.solved;
            break;
        }
        if (E < best) {  // the nearest iterate inside the limits so far
            bool inside = true;
            for (index_t j = 0; j < n; ++j) trial[j] = q[j];
            wrap(trial, lower, upper, n);
            for (index_t j = 0; j < n; ++j) inside = inside && lower[j] <= trial[j] && trial[j] <= upper[j];
            if (inside) {
                best = E;
                for (index_t j = 0; j < n; ++j) answer[j] = trial[j];
            }
        }
        const int slot = (it - 1) % STALL_WINDOW;
        if (it > STALL_WINDOW && std::abs(E - history[slot]) <= STALL_CHANGE * history[slot]) {
            result.stalled = true;
            break;
        }
        history[slot] = E;
        const double lam = proportional ? arm.damping * E : arm.damping;
        bool finite;
        if (row_space) {
            // g = J^T S (S J J^T S + lam I)^-1 S e (see Damping) over the joints not held.
            // The limits as an active set: a joint the step would carry past its limit is
            // held where it is and the step taken anew by the others, whose self-motion
            // makes up for it. Without this a redundant arm whose goal needs a joint near
            // its limit converges outside the limits from most starts (measured on the
            // 7-joint Panda targets its workspace missed: from 400 random starts each, 0-17 %
            // reached them inside the limits, 70-100 % outside); with it from 30 random
            // starts each 1-15 succeed where 0-4 did, and from starts near the goal in as
            // many iterations as without.
            for (index_t j = 0; j < n; ++j) held[j] = 0;
            finite = false;
            for (index_t pass = 0; pass < n; ++pass) {
                double M[36], y[6];
                for (int a = 0; a < m; ++a) {
                    const double* ja = J + rows[a] * n;
                    y[a] = root[a] * e[rows[a]];
                    for (int b = 0; b <= a; ++b) {
                        const double* jb = J + rows[b] * n;
                        double acc = 0.0;
                        for (index_t j = 0; j < n; ++j)
                            if (!held[j]) acc += ja[j] * jb[j];
                        const double v = root[a] * root[b] * acc;
                        M[a * m + b] = v;
                        M[b * m + a] = v;
                    }
                    M[a * m + a] += lam;
                }
                finite = pivoted_solve(M, y, m);
                bool past = false;
                for (index_t j = 0; j < n; ++j) {
                    double acc = 0.0;
                    if (!held[j])
                        for (int a = 0; a < m; ++a) acc += J[rows[a] * n + j] * root[a] * y[a];
                    g[j] = acc;
                }
                for (index_t j = 0; j < n; ++j)
                    if (!held[j] && !(lower[j] <= q[j] + g[j] && q[j] + g[j] <= upper[j])) {
                        held[j] = 1;
                        past = true;
                    }
                if (!past || !finite) break;
            }
            // (a joint held in the last pass keeps its place: the iterates stay inside)
            for (index_t j = 0; j < n; ++j)
                if (held[j]) g[j] = 0.0;
        } else {
            column_normal_equations(ConstMatrixRef(J, 6, n), W, e, MatrixRef(A, n, n), g);
            for (index_t i = 0; i < n; ++i) A[i * n + i] += lam;
            finite = pivoted_solve(MatrixRef(A, n, n), g);  // g becomes the step
        }
        for (index_t j = 0; j < n; ++j) {
            q[j] += g[j];
            finite = finite && std::isfinite(q[j]);
        }
        if (!finite) break;
    }
    if (result.solved)
        for (index_t j = 0; j < n; ++j) answer[j] = q[j];
    arm.chain.forward(answer, T);
    const FrameError err = frame_error(T, goal);
    result.position = err.position;
    result.angle = err.angle;
    // the answer lies inside the limits in every case, so its errors decide: an unsolved
    // search's nearest inside point may still be within tol (a solution on a limit, whose
    // last step left it by a rounding: measured on a Puma 560, 9e-10 m)
    result.success = (result.solved || options.max_iter > 0) && err.position <= options.tol &&
                     (W[3] == 0.0 || err.angle <= options.tol);
    const index_t robot = arm.robot_joints();
    for (index_t j = 0; j < robot; ++j) q_robot[j] = arm.configuration[static_cast<std::size_t>(j)];
    for (index_t j = 0; j < n; ++j) q_robot[arm.columns[static_cast<std::size_t>(j)]] = answer[j];
    return result;
}

/// `solve` for B targets: goals (B x 16), starts (B x n, row stride ld_start), answers
/// into q_robot (B x arm.robot_joints()) and results (B), over `workers` threads (one
/// workspace each).
inline void solve_batch(const Arm& arm, const double* goals, const double* starts,
                        index_t ld_start, index_t B, const SolveOptions& options,
                        double* q_robot, SolveResult* results, int workers = 1) {
    const index_t robot = arm.robot_joints();
    parallel_slices(B, workers, [&](index_t lo, index_t hi) {
        SolveWorkspace ws(arm.joints());
        for (index_t b = lo; b < hi; ++b)
            results[b] = solve(arm, goals + 16 * b, starts + ld_start * b, options, ws,
                               q_robot + robot * b);
    });
}

/// Where a goal frame's pose components go in a PSOM query, and where a completion row
/// holds the start of each chain joint.
struct PoseInputs {
    /// For pose component f (x y z, then approach ax ay az, then normal nx ny nz, as
    /// psom.kinematics.pose_vectors orders them; 3 or 9 of them): its slot in the query of
    /// the completion's searched components.
    std::vector<index_t> slots;
    /// For each chain joint: the column of a completion row's x part that holds its answer.
    std::vector<index_t> joints;
};

/// Pose component f of frame G (row-major 4 x 4): position (column 3), approach (column
/// 2), normal (column 0), the book's pose space (Sect. 8.2).
inline double pose_component(const double* G, index_t f) {
    const index_t group = f / 3;
    const index_t column = group == 0 ? 3 : (group == 1 ? 2 : 0);
    return G[4 * (f % 3) + column];
}

/// Refinements one target may take by default: the warm start (if any), the PSOM's answer,
/// then the seeds nearest the goal in pose space, after NEAREST_FIRST of them alternating
/// with random restarts (see `IKRequest::attempts`). Measured on 5000 targets drawn over
/// the full joint limits of each of a Puma 560, UR5, KR5, IRB 140, 7-joint Panda and LBR,
/// with psom.robotics.workspace and with a plain 3^n model: success 99.86-100 % within 24
/// attempts, 99.96-100 % within 32 (IRB 140, plain model: 99.86 / 99.96 %). Most targets
/// take one or two (mean 1.2 - 2.1), so the budget costs where the first refinements fail:
/// an out-of-reach goal takes all 32 (UR5: ~0.9 ms against ~0.7 ms for 24).
constexpr int DEFAULT_ATTEMPTS = 32;
/// Fallback attempts from the seeds nearest the goal's pose before random restarts join them
/// (then every other fallback attempt starts at a point drawn uniformly inside the limits).
/// The nearest seeds of a target lie in few basins: on the targets over the full limits that
/// 24 nearest seeds missed (Puma 560, UR5, Panda, 2-6 in 5000 each), 15-49 % of random
/// starts inside the limits reached the goal, the next 40 nearest seeds only after many.
constexpr int NEAREST_FIRST = 4;
/// Default `IKRequest::separation` (radians): fallback seeds closer than this to a tried one
/// in every joint would most likely refine to the same answer.
constexpr double DEFAULT_SEPARATION = 0.5;
/// Default `IKRequest::jump` (radians): a warm start's answer that moved a joint further than
/// this from q0 has left its branch (a control loop's consecutive goals are close).
constexpr double DEFAULT_JUMP = 0.5;

/// Per-call choices of `InverseKinematics::solve`.
struct IKRequest {
    /// Most refinements for one target (>= 1): the warm start, the PSOM's answer, then the
    /// model nodes nearest the goal's pose (with `InverseKinematics::seeds` set), after
    /// NEAREST_FIRST of them alternating with random restarts inside the limits, each at
    /// least `separation` from every seed tried in some joint.
    int attempts = DEFAULT_ATTEMPTS;
    double separation = DEFAULT_SEPARATION;
    double jump = DEFAULT_JUMP;
    /// Warm start: a whole-robot configuration per target (robot_joints() doubles, row
    /// stride robot_joints() in a batch) or null. The refinement from it comes first; the
    /// PSOM is asked only when it fails or moves a joint further than `jump`.
    const double* q0 = nullptr;
    /// Limits of the chain joints for this call (n each, chain order), or null: the arm's.
    /// The PSOM's search keeps its prepared box; its answer is clipped into these.
    const double* lower = nullptr;
    const double* upper = nullptr;
};

/// Per-thread scratch of `InverseKinematics` (make it with its workspace()).
struct IKWorkspace {
    psom::Workspace completion;
    SolveWorkspace refine;
    std::vector<double> x, start, restart;
    /// the fallback's state for the current target: its random restarts' generator and the
    /// nearest seeds it has tried
    std::uint64_t draws = 0;
    int nearest = 0;
    // the fallback's node ranking, its tried seeds, the best failure and a jumped warm answer
    std::vector<double> distance, tried, best, jumped;
    std::vector<index_t> order;
};

/// The final fate of a target's answer (the same codes as psom::Status).
enum class Fate : int {
    matched = 0,       ///< the returned q reaches the goal within tol inside the limits
    nearest = 2,       ///< no attempt reached it inside the limits, and the one of least error
                       ///< (whose answer is returned) ended on a local minimum of the error or
                       ///< reached the goal only outside the limits: an out-of-reach goal
    not_converged = 3  ///< no attempt reached it; the least-error one ended otherwise
                       ///< (iteration limit, non-finite step)
};

/// One target's answer besides the arrays `InverseKinematics::solve` writes.
struct IKAnswer {
    SolveResult refined;  ///< the returned answer's refinement (max_iter 0: the PSOM answer's)
    Status status = Status::not_converged;  ///< the PSOM completion's fate (the seed's)
    bool searched = false;                  ///< the PSOM was asked (false: warm answer)
    int search_iterations = 0;              ///< the PSOM search's steps
    Fate fate = Fate::not_converged;        ///< the returned answer's fate
    int attempts = 0;                       ///< refinements run
    int evaluations = 0;                    ///< error evaluations of all of them
};

/// PSOM completion of goal frames to joint angles, then the exact refinement (`solve`) from
/// the PSOM's answer, with a warm start and a fallback over further seeds (`IKRequest`):
/// psom.robotics.ik without Python. Immutable once built and thread-safe; every call works
/// in the caller's IKWorkspace and allocates nothing once the workspace fits.
class InverseKinematics {
public:
    /// ``completion``: the prepared completion of the model joints from the pose
    /// components; ``metric``: its metric of the searched components (k); ``arm``: the
    /// refining chain; ``pose``: how the two connect. Throws RoboticsError if they
    /// do not fit together.
    InverseKinematics(PreparedCompletion completion, std::vector<double> metric, Arm arm,
                      PoseInputs pose)
        : completion_(std::move(completion)), metric_(std::move(metric)), arm_(std::move(arm)),
          pose_(std::move(pose)) {
        arm_.validate();
        const index_t k = completion_.searched(), d = completion_.components();
        const index_t f = static_cast<index_t>(pose_.slots.size());
        need(f == 3 || f == 9, "pose slots: 3 (position) or 9 (pose) components");
        need(k == f, "the completion searches " + std::to_string(k) +
                         " components, the pose gives " + std::to_string(f));
        need(static_cast<index_t>(metric_.size()) == k,
             "metric: one weight per searched component");
        std::vector<bool> taken(static_cast<std::size_t>(k), false);
        for (index_t slot : pose_.slots) {
            need(slot >= 0 && slot < k && !taken[static_cast<std::size_t>(slot)],
                 "pose slots: a permutation of the query's slots");
            taken[static_cast<std::size_t>(slot)] = true;
        }
        for (double p : metric_) need(std::isfinite(p) && p >= 0.0, "metric: finite and >= 0");
        need(static_cast<index_t>(pose_.joints.size()) == arm_.joints(),
             "joints: one row column per chain joint");
        for (index_t c : pose_.joints)
            need(c >= 0 && c < d, "joints: a column of the row's x part");
        // pose models fix the rotation: weights of the rotation error and a 9-component pose
        // go together, but a caller may weigh as it likes, so this is not enforced
    }

    /// The fallback's seeds: ``count`` configurations (count x n, chain order, e.g. the model's
    /// nodes) with their pose components (count x f, in pose-component order), ranked per
    /// target by the metric distance of those to the goal's. ``first``: try them before the
    /// PSOM (a seed table that covers the joint space densely, as a workspace's grid: its
    /// nearest entry starts the refinement in the right basin more often than a coarse
    /// PSOM's search over the full limits, at a fraction of the search's cost), the PSOM's
    /// answer then being the last attempt. Throws RoboticsError for a non-finite entry.
    void seeds(const double* features, const double* joints, index_t count, bool first = false) {
        seeds_first_ = first;
        const index_t f = static_cast<index_t>(pose_.slots.size()), n = arm_.joints();
        need(count >= 0, "seeds: count >= 0");
        seed_features_.assign(features, features + count * f);
        seed_joints_.assign(joints, joints + count * n);
        for (double v : seed_features_) need(std::isfinite(v), "seeds: finite pose components");
        for (double v : seed_joints_) need(std::isfinite(v), "seeds: finite joint values");
        seed_count_ = count;
    }
    index_t seed_count() const { return seed_count_; }

    const PreparedCompletion& completion() const { return completion_; }
    const Arm& arm() const { return arm_; }
    const PoseInputs& pose() const { return pose_; }
    /// Doubles of one completion row.
    index_t width() const { return completion_.width(); }
    /// Doubles of one `solve_batch` output row: the completion row, the whole-robot answer,
    /// then position and rotation error, success (1 or 0), the refinements' evaluations, the
    /// fate's code, the attempts, the seed's status code (-1: not searched, a warm answer) and
    /// the PSOM search's steps.
    index_t row_width() const { return width() + arm_.robot_joints() + TAIL; }
    static constexpr index_t TAIL = 8;

    IKWorkspace workspace() const {
        IKWorkspace ws;
        fit(ws);
        return ws;
    }

    /// Grows ``ws`` to fit this solver and ``attempts``; nothing is allocated when it already
    /// fits, so one workspace a thread keeps serves every solver it calls.
    void fit(IKWorkspace& ws, int attempts = DEFAULT_ATTEMPTS) const {
        ws.refine.reserve(arm_.joints());
        const std::size_t k = static_cast<std::size_t>(completion_.searched());
        const std::size_t n = static_cast<std::size_t>(arm_.joints());
        const std::size_t robot = static_cast<std::size_t>(arm_.robot_joints());
        const std::size_t N = static_cast<std::size_t>(seed_count_);
        const std::size_t a = static_cast<std::size_t>(std::max(attempts, 1));
        if (ws.x.size() < k) ws.x.resize(k);
        if (ws.start.size() < n) ws.start.resize(n);
        if (ws.restart.size() < n) ws.restart.resize(n);
        if (ws.distance.size() < N) ws.distance.resize(N);
        if (ws.order.size() < N) ws.order.resize(N);
        if (ws.tried.size() < a * n) ws.tried.resize(a * n);
        if (ws.best.size() < robot) ws.best.resize(robot);
        if (ws.jumped.size() < robot) ws.jumped.resize(robot);
        // (PreparedCompletion::complete grows ws.completion itself)
    }

    /// One goal frame G (row-major 4 x 4, a rigid transform: check it with `rigid`):
    /// writes the completion row (width(); NaN where the PSOM was not asked) and the
    /// whole-robot answer q_robot (arm().robot_joints()). ``options.max_iter`` 0: the PSOM's
    /// answer, unrefined (no warm start, no fallback). ``ws`` must fit (`fit`) the request's
    /// attempts.
    ///
    /// Order: the warm start (request.q0), accepted if it succeeds within `jump`; the PSOM's
    /// answer; the seeds nearest the goal. The first success ends it (with a jumped warm
    /// success too: the one nearer q0). Without a success the answer is the attempt's
    /// nearest point inside the limits with the least error.
    IKAnswer solve(const double* G, const SolveOptions& options, IKWorkspace& ws, double* row,
                   double* q_robot, const IKRequest& request = IKRequest()) const {
        const index_t n = arm_.joints(), robot = arm_.robot_joints();
        const int budget = options.max_iter == 0 ? 1 : std::max(request.attempts, 1);
        IKAnswer answer;
        start_fallback(G, ws);
        bool have_best = false, have_jumped = false;
        double best_score = std::numeric_limits<double>::infinity(), jumped_distance = 0.0;
        SolveResult best_result, jumped_result;
        const double rotation = arm_.weights[3] == 0.0 ? 0.0 : 1.0;
        // one attempt from `start` (chain order): true if it ends the search
        auto attempt = [&](const double* start) {
            for (index_t j = 0; j < n; ++j) ws.tried[static_cast<std::size_t>(answer.attempts * n + j)] = start[j];
            const SolveResult r = robotics::solve(arm_, G, start, options, ws.refine, q_robot,
                                                  request.lower, request.upper);
            ++answer.attempts;
            answer.evaluations += r.evaluations;
            if (r.success) {
                answer.refined = r;
                return true;
            }
            const double score = r.position * r.position + rotation * r.angle * r.angle;
            if (!have_best || score < best_score) {
                have_best = true;
                best_score = score;
                best_result = r;
                for (index_t j = 0; j < robot; ++j) ws.best[static_cast<std::size_t>(j)] = q_robot[j];
            }
            return false;
        };
        auto distance_to_q0 = [&](const double* q) {
            double far = 0.0;
            for (index_t j = 0; j < n; ++j) {
                const index_t c = arm_.columns[static_cast<std::size_t>(j)];
                far = std::max(far, std::abs(q[c] - request.q0[c]));
            }
            return far;
        };
        bool done = false;
        if (request.q0 != nullptr && options.max_iter > 0) {
            for (index_t j = 0; j < n; ++j)
                ws.start[static_cast<std::size_t>(j)] = request.q0[arm_.columns[static_cast<std::size_t>(j)]];
            if (attempt(ws.start.data())) {
                const double far = distance_to_q0(q_robot);
                if (far <= request.jump) {
                    done = true;
                } else {  // a success on another branch: kept, but the PSOM is asked
                    have_jumped = true;
                    jumped_distance = far;
                    jumped_result = answer.refined;
                    for (index_t j = 0; j < robot; ++j) ws.jumped[static_cast<std::size_t>(j)] = q_robot[j];
                }
            }
        }
        if (!done && seeds_first_ && seed_count_ > 0 && options.max_iter > 0 &&
            answer.attempts < budget - 1)
            done = fall_back(G, ws, request, budget - 1, answer.attempts, attempt);
        if (done) {
            for (index_t i = 0; i < width(); ++i) row[i] = std::numeric_limits<double>::quiet_NaN();
        } else {
            const index_t f = static_cast<index_t>(pose_.slots.size());
            for (index_t i = 0; i < f; ++i)
                ws.x[static_cast<std::size_t>(pose_.slots[static_cast<std::size_t>(i)])] =
                    pose_component(G, i);
            completion_.complete(ws.x.data(), metric_.data(), row, ws.completion);
            for (index_t j = 0; j < n; ++j)
                ws.start[static_cast<std::size_t>(j)] = row[pose_.joints[static_cast<std::size_t>(j)]];
            const double* stats = row + completion_.layout().stats();
            answer.searched = true;
            answer.search_iterations = static_cast<int>(stats[1]);
            answer.status = static_cast<Status>(static_cast<int>(stats[5]));
            done = answer.attempts < budget && attempt(ws.start.data());
            if (!done && answer.attempts < budget && seed_count_ > 0) done = fall_back(G, ws, request, budget, answer.attempts, attempt);
        }
        if (have_jumped && (!done || distance_to_q0(q_robot) > jumped_distance)) {
            for (index_t j = 0; j < robot; ++j) q_robot[j] = ws.jumped[static_cast<std::size_t>(j)];
            answer.refined = jumped_result;
            done = true;
        }
        if (done) {
            answer.fate = Fate::matched;
        } else {
            for (index_t j = 0; j < robot; ++j) q_robot[j] = ws.best[static_cast<std::size_t>(j)];
            answer.refined = best_result;
            answer.fate = best_result.stalled || best_result.outside ? Fate::nearest
                                                                     : Fate::not_converged;
        }
        return answer;
    }

    /// B goal frames (B x 16): rows of out (B x row_width()) over `workers` threads
    /// (psom::parallel_slices, a workspace each; each answer is the same bits in any
    /// batch). Returns -1, or the index of the first goal that is not rigid to
    /// ``rigid_tol`` (then nothing is done).
    index_t solve_batch(const double* goals, index_t B, const SolveOptions& options,
                        double rigid_tol, double* out, int workers = 1,
                        const IKRequest& request = IKRequest()) const {
        const index_t bad = first_non_rigid(goals, B, rigid_tol);
        if (bad >= 0) return bad;
        parallel_slices(B, workers, [&](index_t lo, index_t hi) {
            IKWorkspace ws;
            fit(ws, request.attempts);
            solve_rows(goals, lo, hi, options, out, ws, request);
        });
        return -1;
    }

    /// The same on the calling thread in the caller's workspace (fitted first; then
    /// allocation-free): a control loop's call.
    index_t solve_batch(const double* goals, index_t B, const SolveOptions& options,
                        double rigid_tol, double* out, IKWorkspace& ws,
                        const IKRequest& request = IKRequest()) const {
        const index_t bad = first_non_rigid(goals, B, rigid_tol);
        if (bad >= 0) return bad;
        fit(ws, request.attempts);
        solve_rows(goals, 0, B, options, out, ws, request);
        return -1;
    }

    /// Every distinct solution of goal G inside the limits that `attempts` refinements find
    /// (the PSOM's answer, then the seeds nearest the goal; no early stop): at most
    /// ``capacity`` whole-robot configurations into ``solutions`` (capacity x robot_joints()),
    /// two being distinct when some joint differs by more than ``distinct`` (radians), sorted
    /// by Euclidean distance to request.q0 when given (else in the order found). Returns
    /// their number. ``ws`` must fit the request's attempts.
    index_t solve_all(const double* G, const SolveOptions& options, IKWorkspace& ws,
                      double* row, double* solutions, index_t capacity, double distinct,
                      const IKRequest& request) const {
        const index_t n = arm_.joints(), robot = arm_.robot_joints();
        const int budget = std::max(request.attempts, 1);
        index_t found = 0;
        int attempts = 0;
        start_fallback(G, ws);
        double* q_robot = ws.best.data();
        auto attempt = [&](const double* start) {
            for (index_t j = 0; j < n; ++j) ws.tried[static_cast<std::size_t>(attempts * n + j)] = start[j];
            const SolveResult r = robotics::solve(arm_, G, start, options, ws.refine, q_robot,
                                                  request.lower, request.upper);
            ++attempts;
            if (!r.success || found >= capacity) return r.success;
            for (index_t s = 0; s < found; ++s) {
                double far = 0.0;
                for (index_t j = 0; j < robot; ++j) far = std::max(far, std::abs(solutions[s * robot + j] - q_robot[j]));
                if (far <= distinct) return true;   // found before
            }
            for (index_t j = 0; j < robot; ++j) solutions[found * robot + j] = q_robot[j];
            ++found;
            return true;
        };
        const index_t f = static_cast<index_t>(pose_.slots.size());
        for (index_t i = 0; i < f; ++i)
            ws.x[static_cast<std::size_t>(pose_.slots[static_cast<std::size_t>(i)])] = pose_component(G, i);
        completion_.complete(ws.x.data(), metric_.data(), row, ws.completion);
        for (index_t j = 0; j < n; ++j)
            ws.start[static_cast<std::size_t>(j)] = row[pose_.joints[static_cast<std::size_t>(j)]];
        attempt(ws.start.data());
        if (attempts < budget && seed_count_ > 0) fall_back(G, ws, request, budget, attempts, attempt, true);
        if (request.q0 != nullptr) {  // insertion sort by distance to q0 (a few solutions)
            auto d2 = [&](const double* q) {
                double acc = 0.0;
                for (index_t j = 0; j < robot; ++j) acc += (q[j] - request.q0[j]) * (q[j] - request.q0[j]);
                return acc;
            };
            for (index_t a = 1; a < found; ++a)
                for (index_t b = a; b > 0 && d2(solutions + b * robot) < d2(solutions + (b - 1) * robot); --b)
                    for (index_t j = 0; j < robot; ++j) std::swap(solutions[b * robot + j], solutions[(b - 1) * robot + j]);
        }
        return found;
    }

    /// Follow a path of B goal frames on the calling thread: each goal warm-started
    /// (`IKRequest::q0`) from the last successful answer before it (the first from
    /// ``q_start``, a whole-robot configuration, or the PSOM if null), so consecutive answers
    /// stay on one branch. Rows as `solve_batch`; returns -1 or the first non-rigid goal.
    index_t follow(const double* goals, index_t B, const SolveOptions& options, double rigid_tol,
                   double* out, IKWorkspace& ws, const IKRequest& request,
                   const double* q_start) const {
        const index_t bad = first_non_rigid(goals, B, rigid_tol);
        if (bad >= 0) return bad;
        fit(ws, request.attempts);
        const index_t W = width(), robot = arm_.robot_joints(), stride = row_width();
        IKRequest one = request;
        one.q0 = q_start;
        for (index_t b = 0; b < B; ++b) {
            solve_rows(goals, b, b + 1, options, out, ws, one, false);
            const double* row = out + stride * b;
            // a failed step does not become the next start: it is off the path
            if (row[W + robot + 2] != 0.0) one.q0 = row + W;
        }
        return -1;
    }

private:
    static void need(bool ok, const std::string& what) {
        if (!ok) throw RoboticsError("InverseKinematics: " + what);
    }

    /// The fallback's state for goal G: no nearest seed tried yet, and the random restarts'
    /// generator seeded by G's bits (the same restarts for a goal in any batch, on any thread
    /// and machine: integer arithmetic only).
    static void start_fallback(const double* G, IKWorkspace& ws) {
        std::uint64_t h = 0x9E3779B97F4A7C15ull;
        for (int i = 0; i < 12; ++i) {
            std::uint64_t bits;
            std::memcpy(&bits, G + i, sizeof bits);
            h = mix(h ^ bits);
        }
        ws.draws = h;
        ws.nearest = 0;
    }

    /// splitmix64's finaliser: a well-mixed 64-bit hash of x.
    static std::uint64_t mix(std::uint64_t x) {
        x ^= x >> 30;
        x *= 0xBF58476D1CE4E5B9ull;
        x ^= x >> 27;
        x *= 0x94D049BB133111EBull;
        return x ^ (x >> 31);
    }

    /// The next of a splitmix64 sequence as a double in [0, 1) (53 random bits).
    static double uniform(std::uint64_t& state) {
        state += 0x9E3779B97F4A7C15ull;
        return static_cast<double>(mix(state) >> 11) * 0x1.0p-53;
    }

    /// The fallback: refine from the seeds nearest the goal's pose (metric distance of their
    /// pose components), after NEAREST_FIRST of them every other attempt from a random point
    /// inside the limits (`start_fallback`'s generator), skipping seeds within `separation` of
    /// a tried one in every joint, until one succeeds or `budget` attempts are spent.
    template <class Attempt>
    bool fall_back(const double* G, IKWorkspace& ws, const IKRequest& request, int budget,
                   const int& attempts, Attempt& attempt, bool all = false) const {
        const index_t f = static_cast<index_t>(pose_.slots.size()), n = arm_.joints();
        double goal[9];
        for (index_t i = 0; i < f; ++i) goal[i] = pose_component(G, i);
        double* dist = ws.distance.data();
        index_t* order = ws.order.data();
        double p[9];
        for (index_t i = 0; i < f; ++i)
            p[i] = metric_[static_cast<std::size_t>(pose_.slots[static_cast<std::size_t>(i)])];
        const double* x = seed_features_.data();
        for (index_t a = 0; a < seed_count_; ++a, x += f) {
            double acc = 0.0;
            for (index_t i = 0; i < f; ++i) {
                const double r = x[i] - goal[i];
                acc += p[i] * r * r;
            }
            dist[a] = acc;
            order[a] = a;
        }
        // one seed: skipped when within `separation` of a tried one in every joint (clipped as
        // the refinement clips them); true when its attempt ends the search
        auto try_seed = [&](const double* seed) {
            for (int t = 0; t < attempts; ++t) {
                const double* tried = ws.tried.data() + static_cast<std::size_t>(t) * static_cast<std::size_t>(n);
                double far = 0.0;
                for (index_t j = 0; j < n; ++j) {
                    const double lo = request.lower ? request.lower[j] : arm_.lower[static_cast<std::size_t>(j)];
                    const double hi = request.upper ? request.upper[j] : arm_.upper[static_cast<std::size_t>(j)];
                    far = std::max(far, std::abs(std::min(std::max(seed[j], lo), hi) - std::min(std::max(tried[j], lo), hi)));
                }
                if (far < request.separation) return false;
            }
            return attempt(seed) && !all;
        };
        if (all) {  // every attempt runs: rank the nearest few once (ties to the lower index)
            auto nearer = [dist](index_t a, index_t b) {
                return dist[a] < dist[b] || (dist[a] == dist[b] && a < b);
            };
            const index_t ranked = std::min<index_t>(seed_count_, 16 * static_cast<index_t>(budget));
            std::partial_sort(order, order + ranked, order + seed_count_, nearer);
            for (index_t r = 0; r < ranked && attempts < budget; ++r)
                try_seed(seed_joints_.data() + order[r] * n);
            return false;
        }
        // The nearest unused seed by a linear scan per pick (ties to the lower index: the same
        // seeds in any batch and on any thread): most fallbacks take one or two picks, where
        // sorting a seed table of 10^3 - 10^4 entries cost more than the refinements
        // (measured: a partial sort of 4825 seeds to 384 took ~40 us a target). After
        // NEAREST_FIRST of them every other attempt is a random restart.
        const double taken = std::numeric_limits<double>::infinity();
        for (int pick = 0; pick < 4 * budget && attempts < budget; ++pick) {
            if (ws.nearest >= NEAREST_FIRST && (ws.nearest - NEAREST_FIRST) % 2 == 0) {
                ++ws.nearest;   // (counts the restart's turn)
                double* r = ws.restart.data();
                for (index_t j = 0; j < n; ++j) {
                    const double lo = request.lower ? request.lower[j] : arm_.lower[static_cast<std::size_t>(j)];
                    const double hi = request.upper ? request.upper[j] : arm_.upper[static_cast<std::size_t>(j)];
                    r[j] = lo + uniform(ws.draws) * (hi - lo);
                }
                if (try_seed(r)) return true;
                continue;
            }
            index_t at = -1;
            double least = taken;
            for (index_t a = 0; a < seed_count_; ++a)
                if (dist[a] < least) {
                    least = dist[a];
                    at = a;
                }
            if (at < 0) break;
            dist[at] = taken;
            ++ws.nearest;
            if (try_seed(seed_joints_.data() + at * n)) return true;
        }
        return false;
    }

    void solve_rows(const double* goals, index_t lo, index_t hi, const SolveOptions& options,
                    double* out, IKWorkspace& ws, const IKRequest& request,
                    bool q0_per_row = true) const {
        const index_t W = width(), robot = arm_.robot_joints(), stride = row_width();
        IKRequest one = request;
        for (index_t b = lo; b < hi; ++b) {
            double* row = out + stride * b;
            if (request.q0 != nullptr && q0_per_row) one.q0 = request.q0 + robot * b;
            const IKAnswer a = solve(goals + 16 * b, options, ws, row, row + W, one);
            double* tail = row + W + robot;
            tail[0] = a.refined.position;
            tail[1] = a.refined.angle;
            tail[2] = a.fate == Fate::matched ? 1.0 : 0.0;
            tail[3] = a.evaluations;
            tail[4] = static_cast<double>(static_cast<int>(a.fate));
            tail[5] = a.attempts;
            tail[6] = a.searched ? static_cast<double>(static_cast<int>(a.status)) : -1.0;
            tail[7] = a.search_iterations;
        }
    }

    PreparedCompletion completion_;
    std::vector<double> metric_;
    Arm arm_;
    PoseInputs pose_;
    index_t seed_count_ = 0;
    bool seeds_first_ = false;
    std::vector<double> seed_features_, seed_joints_;
};

}  // namespace robotics
}  // namespace psom

#endif  // PSOM_ROBOTICS_HPP
