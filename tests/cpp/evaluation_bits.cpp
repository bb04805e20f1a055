// A hash of the bits of w, the Jacobian and the Hessian of random tensor-product manifolds
// (m = 1..7 axes, k = 1..17 components, points inside and outside the node box), printed
// for tests/test_core.py: built with and without the AVX2 GEMM (PSOM_NO_AVX2), at different
// optimisation levels, the programs must print the same hash.
#include <psom/completion.hpp>
#include <cstdio>
#include <cstring>
#include <random>
int main() {
  std::mt19937 g(5); std::uniform_real_distribution<double> u(-1, 1);
  unsigned long long h = 1469598103934665603ULL;
  auto mix = [&](double x) { unsigned long long b; std::memcpy(&b, &x, 8); h = (h ^ b) * 1099511628211ULL; };
  for (int m = 1; m <= 7; ++m) for (int k : {1, 3, 9, 17}) {
    std::vector<psom::LagrangeAxis> axes; long N = 1;
    for (int v = 0; v < m; ++v) { int n = 2 + ((v + k) % 5); std::vector<double> x(n); for (int i = 0; i < n; ++i) x[i] = i + 0.3 * u(g); axes.push_back(psom::LagrangeAxis::from_nodes(x.data(), n)); N *= n; }
    std::vector<double> W(N * k); for (auto& w : W) w = u(g);
    psom::TensorEvaluator ev(axes, W.data(), k);
    std::vector<double> work(std::max(ev.work_size(), ev.hessian_work_size())), w(k), Jt(m * k), H(m * m * k), s(m);
    for (int t = 0; t < 300; ++t) {
      for (int v = 0; v < m; ++v) s[v] = 3 * u(g) + 1.5;
      ev.evaluate(s.data(), w.data(), Jt.data(), work.data()); for (double x : w) mix(x); for (double x : Jt) mix(x);
      ev.evaluate(s.data(), w.data(), nullptr, work.data()); for (double x : w) mix(x);
      ev.evaluate_hessian(s.data(), w.data(), Jt.data(), H.data(), work.data()); for (double x : H) mix(x);
    }
  }
  std::printf("%016llx\n", h);
}
