// A hash of the bits of w and the Jacobian of random kernel manifolds (every family, m = 1..7
// axes, k = 1..9 components with parameter components among them, N = 1..103 centres so the
// AVX2 blocks of four and their tails both run, points near and far from the centres; and
// Gaussians over lattices of centres, in tensor form),
// then the largest error of detail::exp_nonpositive against std::exp in units in the last
// place over [-745, 0] (normal results). Printed for tests/test_kernel.py: built with and
// without AVX2 (PSOM_NO_AVX2) at different optimisation levels, the hashes must agree.
#include <psom/kernel.hpp>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <random>
int main() {
  std::mt19937 g(7); std::uniform_real_distribution<double> u(-1, 1);
  unsigned long long h = 1469598103934665603ULL;
  auto mix = [&](double x) { unsigned long long b; std::memcpy(&b, &x, 8); h = (h ^ b) * 1099511628211ULL; };
  // w and the Jacobian (and w alone) at 40 points: on a centre, near one, or anywhere (up to
  // far away), all mixed into the hash
  auto hash_points = [&](const psom::KernelEvaluator& ev, const std::vector<double>& Z, int N,
                         int m, int k) {
    std::vector<double> work(ev.work_size()), w(k), Jt(m * k), s(m);
    for (int t = 0; t < 40; ++t) {
      const int near = t % N;
      for (int v = 0; v < m; ++v)
        s[v] = t % 5 == 0 ? Z[near * m + v] : t % 5 == 1 ? Z[near * m + v] + 1e-3 * u(g) : (1 + t) * u(g);
      ev.evaluate(s.data(), w.data(), Jt.data(), work.data());
      for (double x : w) mix(x);
      for (double x : Jt) mix(x);
      ev.evaluate(s.data(), w.data(), nullptr, work.data());
      for (double x : w) mix(x);
    }
  };
  for (int family = 0; family <= 4; ++family)
    for (int m = 1; m <= 7; ++m)
      for (int k : {1, 3, 9})
        for (int N : {1, 4, 7, 38, 103}) {
          const int q = (N + m) % 3 == 0 ? 0 : (N + m) % 3 == 1 ? 1 : 1 + m;
          std::vector<double> Z(N * m), C(N * k), sc(m), B(q * k), off(m), half(m);
          std::vector<psom::index_t> axis(k, -1);
          if (k > 1) axis[1] = (m - 1) / 2;  // a parameter component
          for (auto& z : Z) z = 2 * u(g);
          for (auto& c : C) c = u(g);
          for (auto& b : B) b = u(g);
          for (int v = 0; v < m; ++v) { sc[v] = 0.3 + std::abs(u(g)); off[v] = 0.1 * u(g); half[v] = 1 + 0.5 * u(g); }
          psom::KernelEvaluator ev(static_cast<psom::KernelFamily>(family), N, m, k, Z.data(), sc.data(),
                                   C.data(), q, B.data(), off.data(), half.data(), axis.data());
          hash_points(ev, Z, N, m, k);
        }
  // Gaussians over lattices of centres (the tensor form, KernelEvaluator::lattice()): 2-5
  // axes of 2-5 nodes (so the register blocks and their tails both run), centres in a
  // shuffled order, parameter components among the expanded ones
  for (int m = 2; m <= 5; ++m)
    for (int k : {1, 3, 9}) {
      std::vector<int> n(m);
      int N = 1;
      for (int v = 0; v < m; ++v) { n[v] = 2 + (v + k + m) % 4; N *= n[v]; }
      std::vector<double> Z(N * m), C(N * k), sc(m), B((1 + m) * k), off(m), half(m);
      std::vector<std::vector<double>> axes(m);
      for (int v = 0; v < m; ++v) {
        double x = u(g);
        for (int j = 0; j < n[v]; ++j) axes[v].push_back(x += 0.2 + std::abs(u(g)));
        sc[v] = 0.3 + std::abs(u(g)); off[v] = 0.1 * u(g); half[v] = 1 + 0.5 * u(g);
      }
      std::vector<int> order(N);
      for (int i = 0; i < N; ++i) order[i] = i;
      std::shuffle(order.begin(), order.end(), g);
      for (int i = 0; i < N; ++i) {
        int rest = order[i];
        for (int v = m - 1; v >= 0; --v) { Z[i * m + v] = axes[v][rest % n[v]]; rest /= n[v]; }
      }
      for (auto& c : C) c = u(g);
      for (auto& b : B) b = u(g);
      std::vector<psom::index_t> axis(k, -1);
      if (k > 1) axis[1] = m - 1;
      psom::KernelEvaluator ev(psom::KernelFamily::gaussian, N, m, k, Z.data(), sc.data(),
                               C.data(), 1 + m, B.data(), off.data(), half.data(), axis.data());
      if (!ev.lattice()) { std::printf("not a lattice\n"); return 1; }
      hash_points(ev, Z, N, m, k);
    }
  double worst = 0.0;
  for (int i = 0; i <= 2000000; ++i) {
    const double x = -745.0 * i / 2000000.0 + (i % 7) * 1e-9 * (i > 0);
    const double a = psom::detail::exp_nonpositive(x), b = std::exp(x);
    if (b < 2.2250738585072014e-308) continue;  // subnormal: rounded twice, not in ulp of b
    worst = std::max(worst, std::abs(a - b) / (std::nextafter(b, 1e300) - b));
  }
  std::printf("%016llx %.3f\n", h, worst);
}
