// A robot control loop in C++ on a PSOM that Python trained and saved: load the
// model once, then solve one inverse-kinematics target per cycle (no Python, no
// allocation inside the loop), and report latency percentiles and accuracy.
//
//   psom_control_loop MODEL.npz [--cycles N] [--seed S] [--warmup N]
//                     [--given a,b,c] [--answers FILE]
//
// Targets: joint angles q drawn uniformly in the model's domain (from --seed, the
// same stream on every platform) and their poses. When the model's metadata holds
// the arm ("robot": standard DH parameters, as examples/cpp/make_model.py saves
// them), a target is the arm's exact goal frame T(q); each cycle the PSOM
// completes its pose components to joint angles and the exact refinement
// (psom::robotics::InverseKinematics, the toolbox's ik_LM rule) finishes them on
// the arm's own kinematics. Without a robot, a target is the model's own forward
// map w(q), and the PSOM completion alone answers it.
//
// The given components default to every component that is not a joint (parameter)
// coordinate, e.g. the 9 pose components of the Puma pose model. --answers writes
// one line per cycle (%.17g): q drawn (m), target x (k), PSOM answer s* (m),
// status, iterations [, refined q (n), success, position error, rotation error].
// Exit status: 0 when at least 99 % of the targets were matched (and, with an arm,
// solved), 3 otherwise, 1 for a model it cannot use, 2 for bad options.
#include <psom/psom.hpp>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <optional>
#include <string>
#include <vector>

namespace {

// splitmix64: a stream that is the same on every platform (the standard
// distributions are implementation-defined), so a seed names a target set
struct SplitMix64 {
    std::uint64_t state;
    std::uint64_t next() {
        std::uint64_t z = (state += 0x9E3779B97F4A7C15ull);
        z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
        z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
        return z ^ (z >> 31);
    }
    double uniform() { return static_cast<double>(next() >> 11) * 0x1.0p-53; }  // [0, 1)
};

std::vector<std::string> split(const std::string& text) {
    std::vector<std::string> out;
    std::size_t start = 0;
    for (;;) {
        const std::size_t comma = text.find(',', start);
        const std::size_t stop = comma == std::string::npos ? text.size() : comma;
        if (stop > start) out.push_back(text.substr(start, stop - start));
        if (comma == std::string::npos) return out;
        start = comma + 1;
    }
}

// nearest rank on a sorted sample
double percentile(const std::vector<double>& sorted, double q) {
    const std::size_t n = sorted.size();
    std::size_t rank = static_cast<std::size_t>(std::ceil(q / 100.0 * static_cast<double>(n)));
    rank = std::min(std::max<std::size_t>(rank, 1), n);
    return sorted[rank - 1];
}

void print_latency(const char* what, std::vector<double> us) {
    std::sort(us.begin(), us.end());
    double mean = 0.0;
    for (double t : us) mean += t / static_cast<double>(us.size());
    std::printf("latency us (%s): p50 %.2f  p90 %.2f  p99 %.2f  max %.2f  mean %.2f\n", what,
                percentile(us, 50), percentile(us, 90), percentile(us, 99), us.back(), mean);
}

[[noreturn]] void usage(const std::string& why) {
    std::fprintf(stderr,
                 "error: %s\nusage: psom_control_loop MODEL.npz [--cycles N] [--seed S] "
                 "[--warmup N] [--given a,b,c] [--answers FILE]\n",
                 why.c_str());
    std::exit(2);
}

std::vector<double> numbers(const psom::Json* v, const std::string& what, std::size_t n) {
    if (!v || v->type != psom::Json::Type::Array || v->array.size() != n)
        throw psom::Error("metadata robot." + what + ": expected " + std::to_string(n) + " numbers");
    std::vector<double> out;
    for (const psom::Json& x : v->array) {
        if (x.type == psom::Json::Type::Integer && !x.big) out.push_back(static_cast<double>(x.integer));
        else if (x.type == psom::Json::Type::Real) out.push_back(x.real);
        else throw psom::Error("metadata robot." + what + ": expected numbers");
    }
    return out;
}

// The arm of the model's metadata, or nothing: standard DH, one revolute joint per
// lattice axis (the axes' parameter components are the joint angles).
std::optional<psom::robotics::Arm> arm_of(const psom::Model& model) {
    const psom::Json meta = model.metadata();
    const psom::Json* robot = meta.find("robot");
    if (!robot) return std::nullopt;
    const std::size_t n = model.m;
    if (model.parameter_components.end() !=
        std::find(model.parameter_components.begin(), model.parameter_components.end(), -1))
        throw psom::Error("the robot mode needs the joint angles as the model's parameter "
                          "components");
    const auto a = numbers(robot->find("a"), "a", n), d = numbers(robot->find("d"), "d", n);
    const auto alpha = numbers(robot->find("alpha"), "alpha", n);
    const auto offset = numbers(robot->find("offset"), "offset", n);
    double tool_lz = 0.0;
    if (const psom::Json* lz = robot->find("tool_lz")) {
        if (lz->type == psom::Json::Type::Real) tool_lz = lz->real;
        else if (lz->type == psom::Json::Type::Integer && !lz->big) tool_lz = static_cast<double>(lz->integer);
        else throw psom::Error("metadata robot.tool_lz: expected a number");
    }
    const double tool[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, tool_lz, 0, 0, 0, 1};
    std::vector<double> lo(n, -M_PI), hi(n, M_PI);
    if (const psom::Json* qlim = robot->find("qlim")) {
        if (qlim->type != psom::Json::Type::Array || qlim->array.size() != 2)
            throw psom::Error("metadata robot.qlim: expected [lower, upper]");
        lo = numbers(&qlim->array[0], "qlim[0]", n);
        hi = numbers(&qlim->array[1], "qlim[1]", n);
    }
    psom::robotics::Chain chain = psom::robotics::Chain::standard_dh(
        a.data(), d.data(), alpha.data(), offset.data(), static_cast<psom::index_t>(n), nullptr,
        tool);
    return psom::robotics::Arm(std::move(chain), lo.data(), hi.data());
}

}  // namespace

int main(int argc, char** argv) {
    if (argc < 2) usage("no model file given");
    const std::string path = argv[1];
    long cycles = 2000, warmup = 200;
    std::uint64_t seed = 1;
    std::string given_arg, answers_path;
    for (int i = 2; i < argc; ++i) {
        const std::string opt = argv[i];
        if (i + 1 >= argc) usage("option " + opt + " needs a value");
        const std::string value = argv[++i];
        if (opt == "--cycles") cycles = std::atol(value.c_str());
        else if (opt == "--warmup") warmup = std::atol(value.c_str());
        else if (opt == "--seed") seed = std::strtoull(value.c_str(), nullptr, 10);
        else if (opt == "--given") given_arg = value;
        else if (opt == "--answers") answers_path = value;
        else usage("unknown option " + opt);
    }
    if (cycles < 1 || warmup < 0) usage("--cycles must be >= 1 and --warmup >= 0");

    // ---------------------------------------------------------------- set-up (allocates)
    psom::Model model;
    std::optional<psom::robotics::Arm> arm;
    try {
        model = psom::load_model(path);
        arm = arm_of(model);
    } catch (const psom::Error& e) {
        std::fprintf(stderr, "cannot load the model: %s\n", e.what());
        return 1;
    }
    const std::size_t m = model.m;
    std::vector<std::string> given = split(given_arg);
    if (given.empty()) {
        for (std::size_t j = 0; j < model.d; ++j) {
            const auto& pc = model.parameter_components;
            if (std::find(pc.begin(), pc.end(), static_cast<std::ptrdiff_t>(j)) == pc.end())
                given.push_back(model.has_names() ? model.names[j] : std::to_string(j));
        }
    }
    std::vector<psom::index_t> columns;
    try {
        if (model.has_names()) columns = model.columns(given);
        else for (const auto& g : given) columns.push_back(std::stol(g));
    } catch (const std::exception& e) {
        std::fprintf(stderr, "bad --given: %s\n", e.what());
        return 1;
    }
    const std::size_t k = columns.size();
    const psom::Manifold manifold = model.manifold();
    psom::PreparedCompletion completion = manifold.prepare(columns);  // Python's defaults
    completion.tabulate_starts();  // w and Jacobian at every start node: a first look-up
    std::vector<double> p(k);  // the default metric of the given components (Eq. 8.3)
    for (std::size_t kk = 0; kk < k; ++kk) p[kk] = manifold.metric_weights()[columns[kk]];
    const psom::RowLayout L = completion.layout();
    const std::size_t width = static_cast<std::size_t>(completion.width());
    psom::Workspace ws = completion.workspace();

    // the forward map w(q) of the given components, for the targets and the accuracy
    std::vector<psom::LagrangeAxis> bases;
    for (const auto& axis : model.nodes)
        bases.push_back(psom::LagrangeAxis::from_nodes(axis.data(),
                                                       static_cast<psom::index_t>(axis.size())));
    const psom::TensorEvaluator forward = psom::TensorEvaluator::from_lattice(
        bases, model.weights.data(), static_cast<psom::index_t>(model.d), columns);
    std::vector<double> fwork(forward.work_size());

    // the refinement on the arm: PSOM completion (one step, psom.robotics' SEED_STEPS), then
    // the exact ik_LM-style solve; pose component f of a goal frame goes to the query slot
    // of the component named like psom.kinematics.pose_vectors orders them
    std::optional<psom::robotics::InverseKinematics> ik;
    psom::robotics::IKWorkspace iws;
    const psom::robotics::SolveOptions refine = psom::robotics::SolveOptions::for_tolerance(1e-9);
    if (arm) {
        static const char* pose_names[9] = {"rx", "ry", "rz", "ax", "ay", "az", "nx", "ny", "nz"};
        psom::robotics::PoseInputs pose;
        for (std::size_t f = 0; f < k; ++f) {
            const auto at = std::find(given.begin(), given.end(), std::string(pose_names[f]));
            if (f >= 9 || at == given.end()) {
                std::fprintf(stderr, "the robot mode needs the pose components rx..nz given\n");
                return 1;
            }
            pose.slots.push_back(at - given.begin());
        }
        for (std::size_t j = 0; j < m; ++j) pose.joints.push_back(model.parameter_components[j]);
        psom::CompletionOptions seed_options;
        seed_options.xtol = 0.1;   // psom.robotics.SEED_XTOL and SEED_STEPS: the refinement
        seed_options.max_iter = 1; // finishes the job
        psom::PreparedCompletion seeding = manifold.prepare(columns, seed_options);
        seeding.tabulate_starts();
        ik.emplace(std::move(seeding), p, *arm, pose);
        iws = ik->workspace();
    }

    const long total = warmup + cycles;
    std::vector<double> Q(static_cast<std::size_t>(total) * m), X(static_cast<std::size_t>(total) * k);
    std::vector<double> G(arm ? static_cast<std::size_t>(total) * 16 : 0);
    SplitMix64 rng{seed};
    for (long c = 0; c < total; ++c) {
        double* q = Q.data() + c * m;
        for (std::size_t v = 0; v < m; ++v)
            q[v] = model.domain[2 * v] + (model.domain[2 * v + 1] - model.domain[2 * v]) * rng.uniform();
        double* x = X.data() + c * k;
        if (arm) {
            double* T = G.data() + c * 16;
            arm->chain.forward(q, T);
            for (std::size_t f = 0; f < k; ++f)
                x[ik->pose().slots[f]] = psom::robotics::pose_component(T, static_cast<psom::index_t>(f));
        } else {
            forward.evaluate(q, x, nullptr, fwork.data());
        }
    }
    std::vector<double> R(static_cast<std::size_t>(total) * width);
    std::vector<double> latency(static_cast<std::size_t>(cycles));
    std::vector<double> R2(arm ? static_cast<std::size_t>(total) * width : 0);
    std::vector<double> q_refined(arm ? static_cast<std::size_t>(total) * m : 0);
    std::vector<psom::robotics::IKAnswer> answers(arm ? static_cast<std::size_t>(total) : 0);
    std::vector<double> latency_ik(arm ? static_cast<std::size_t>(cycles) : 0);

    // ---------------------------------------------------------------- the loops (no allocation)
    using clock = std::chrono::steady_clock;
    for (long c = 0; c < total; ++c) {  // the PSOM completion alone, Python's default options
        const auto t0 = clock::now();
        completion.complete(X.data() + c * k, p.data(), R.data() + c * width, ws);
        const auto t1 = clock::now();
        if (c >= warmup)
            latency[static_cast<std::size_t>(c - warmup)] =
                std::chrono::duration<double, std::micro>(t1 - t0).count();
    }
    if (arm) {
        for (long c = 0; c < total; ++c) {  // completion + exact refinement on the arm
            const auto t0 = clock::now();
            answers[static_cast<std::size_t>(c)] = ik->solve(
                G.data() + c * 16, refine, iws, R2.data() + c * width, q_refined.data() + c * m);
            const auto t1 = clock::now();
            if (c >= warmup)
                latency_ik[static_cast<std::size_t>(c - warmup)] =
                    std::chrono::duration<double, std::micro>(t1 - t0).count();
        }
    }

    // ---------------------------------------------------------------- report
    long counts[4] = {0, 0, 0, 0}, solved = 0;
    double worst_joint = 0.0, worst_fit = 0.0, sum_joint = 0.0, iterations = 0.0;
    double worst_position = 0.0, worst_angle = 0.0;
    std::vector<double> fit(k);
    for (long c = warmup; c < total; ++c) {
        const double* row = R.data() + c * width;
        const double* q = Q.data() + c * m;
        const double* x = X.data() + c * k;
        counts[static_cast<int>(row[L.stats() + 5])] += 1;
        iterations += row[L.stats() + 1] / static_cast<double>(cycles);
        double joint = 0.0;  // largest joint-angle error, as a fraction of the axis' domain
        for (std::size_t v = 0; v < m; ++v)
            joint = std::max(joint, std::abs(row[L.s() + v] - q[v]) /
                                        (model.domain[2 * v + 1] - model.domain[2 * v]));
        // the answer through the model's forward map: how far its pose is from the target
        forward.evaluate(row + L.s(), fit.data(), nullptr, fwork.data());
        double misfit = 0.0;
        for (std::size_t kk = 0; kk < k; ++kk)
            misfit = std::max(misfit, std::abs(fit[kk] - x[kk]) * std::sqrt(p[kk]));
        worst_joint = std::max(worst_joint, joint);
        worst_fit = std::max(worst_fit, misfit);
        sum_joint += joint / static_cast<double>(cycles);
        if (arm) {
            const auto& a = answers[static_cast<std::size_t>(c)];
            solved += a.refined.success ? 1 : 0;
            worst_position = std::max(worst_position, a.refined.position);
            worst_angle = std::max(worst_angle, a.refined.angle);
        }
    }
    std::printf("model: %s %s, m = %zu, d = %zu, %zu nodes; given %zu components%s\n",
                path.c_str(), model.class_name.c_str(), m, model.d, model.node_count(), k,
                arm ? "; robot: standard DH from the metadata" : "");
    std::printf("cycles: %ld (after %ld warm-up), one IK target per cycle\n", cycles, warmup);
    print_latency("PSOM completion", latency);
    std::printf("status: matched %ld  extrapolated %ld  nearest %ld  not_converged %ld; "
                "mean iterations %.2f\n",
                counts[0], counts[1], counts[2], counts[3], iterations);
    std::printf("accuracy (PSOM): model forward-map misfit max %.3g (of each component's "
                "span); joint error mean %.3g max %.3g (of each axis' domain)\n",
                worst_fit, sum_joint, worst_joint);
    if (arm) {
        print_latency("completion + refinement", latency_ik);
        std::printf("accuracy (refined on the arm): solved %ld of %ld to 1e-9; position error "
                    "max %.3g mm, rotation error max %.3g rad\n",
                    solved, cycles, worst_position, worst_angle);
    }

    // the exit status says whether the loop did its job (CI runs this program): at least 99 %
    // of the targets matched by the PSOM, and with an arm, solved by the refinement
    const double matched_share = static_cast<double>(counts[0]) / static_cast<double>(cycles);
    const double solved_share = static_cast<double>(solved) / static_cast<double>(cycles);
    const bool ok = matched_share >= 0.99 && (!arm || solved_share >= 0.99);
    if (!ok) {
        char solved_text[64] = "";
        if (arm) std::snprintf(solved_text, sizeof solved_text, ", %.1f %% solved", 100.0 * solved_share);
        std::fprintf(stderr, "FAILED: %.1f %% matched%s (at least 99 %% expected)\n",
                     100.0 * matched_share, solved_text);
    }

    if (!answers_path.empty()) {
        std::FILE* out = std::fopen(answers_path.c_str(), "w");
        if (!out) {
            std::fprintf(stderr, "cannot write %s: %s\n", answers_path.c_str(), std::strerror(errno));
            return 1;
        }
        std::fprintf(out, "# m %zu k %zu robot %d: q (m), x (k), s* (m), status, iterations%s\n",
                     m, k, arm ? 1 : 0,
                     arm ? ", refined q (m), success, position error, rotation error" : "");
        for (long c = warmup; c < total; ++c) {
            const double* row = R.data() + c * width;
            for (std::size_t v = 0; v < m; ++v) std::fprintf(out, "%.17g ", Q[c * m + v]);
            for (std::size_t kk = 0; kk < k; ++kk) std::fprintf(out, "%.17g ", X[c * k + kk]);
            for (std::size_t v = 0; v < m; ++v) std::fprintf(out, "%.17g ", row[L.s() + v]);
            std::fprintf(out, "%d %d", static_cast<int>(row[L.stats() + 5]),
                         static_cast<int>(row[L.stats() + 1]));
            if (arm) {
                const auto& a = answers[static_cast<std::size_t>(c)];
                for (std::size_t v = 0; v < m; ++v) std::fprintf(out, " %.17g", q_refined[c * m + v]);
                std::fprintf(out, " %d %.17g %.17g", a.refined.success ? 1 : 0, a.refined.position,
                             a.refined.angle);
            }
            std::fprintf(out, "\n");
        }
        std::fclose(out);
    }
    return ok ? 0 : 3;
}
