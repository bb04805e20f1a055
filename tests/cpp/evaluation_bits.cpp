// The evaluation of random tensor-product manifolds (m = 1..7 axes, k = 1..17 components,
// points inside and outside the node box), for tests/test_core.py, built with the run-time
// chosen kernels and with the portable ones only (PSOM_NO_AVX2), at different optimisation
// levels.
//
// Prints the kernels it ran and a hash of the bits of w, the Jacobian and the Hessian;
// writes every number with its scale (the largest magnitude of its kind in its case) to the
// file named by argv[1], if given, so that two builds can be compared to rounding. Exits 1
// if the three evaluations disagree on the bits of what they share: the values of a
// values-only evaluation, of one with the Jacobian and of one with the Hessian, and the
// Jacobian of the last two (one kernel, one CPU: the same arithmetic for every entry).
#include <psom/completion.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <random>
#include <vector>

int main(int argc, char** argv) {
    std::mt19937 g(5);
    std::uniform_real_distribution<double> u(-1, 1);
    unsigned long long h = 1469598103934665603ULL;
    auto mix = [&](double x) {
        unsigned long long b;
        std::memcpy(&b, &x, 8);
        h = (h ^ b) * 1099511628211ULL;
    };
    std::FILE* out = argc > 1 ? std::fopen(argv[1], "wb") : nullptr;
    // each number with the largest magnitude of its kind (w, Jt, H) in its case
    auto dump = [&](const std::vector<double>& xs) {
        double scale = 0.0;
        for (double x : xs) scale = std::max(scale, std::abs(x));
        for (double x : xs) {
            const double pair[2] = {x, scale};
            if (out) std::fwrite(pair, sizeof pair, 1, out);
        }
    };
    bool same = true;
    for (int m = 1; m <= 7; ++m)
        for (int k : {1, 3, 9, 17}) {
            std::vector<psom::LagrangeAxis> axes;
            long N = 1;
            for (int v = 0; v < m; ++v) {
                int n = 2 + ((v + k) % 5);
                std::vector<double> x(n);
                for (int i = 0; i < n; ++i) x[i] = i + 0.3 * u(g);
                axes.push_back(psom::LagrangeAxis::from_nodes(x.data(), n));
                N *= n;
            }
            std::vector<double> W(N * k);
            for (auto& w : W) w = u(g);
            psom::TensorEvaluator ev(axes, W.data(), k);
            std::vector<double> work(std::max(ev.work_size(), ev.hessian_work_size()));
            std::vector<double> w(k), Jt(m * k), w2(k), w3(k), Jt3(m * k), H(m * m * k), s(m);
            std::vector<double> all_w, all_J, all_H;
            for (int t = 0; t < 150; ++t) {
                for (int v = 0; v < m; ++v) s[v] = 3 * u(g) + 1.5;
                ev.evaluate(s.data(), w.data(), Jt.data(), work.data());
                ev.evaluate(s.data(), w2.data(), nullptr, work.data());
                ev.evaluate_hessian(s.data(), w3.data(), Jt3.data(), H.data(), work.data());
                same = same && w == w2 && w == w3 && Jt == Jt3;
                for (double x : w) mix(x);
                for (double x : Jt) mix(x);
                for (double x : H) mix(x);
                all_w.insert(all_w.end(), w.begin(), w.end());
                all_J.insert(all_J.end(), Jt.begin(), Jt.end());
                all_H.insert(all_H.end(), H.begin(), H.end());
            }
            dump(all_w);
            dump(all_J);
            dump(all_H);
        }
    if (out) std::fclose(out);
    std::printf("%s %016llx\n", psom::detail::kernels(), h);
    if (!same) {
        std::fprintf(stderr, "the evaluations disagree on the bits of the values or the Jacobian\n");
        return 1;
    }
    return 0;
}
