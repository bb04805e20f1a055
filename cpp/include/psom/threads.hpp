// psom/threads.hpp: a batch over std::thread with a deterministic partition. Header-only.
#ifndef PSOM_THREADS_HPP
#define PSOM_THREADS_HPP

#include <exception>
#include <thread>
#include <vector>

#include "linalg.hpp"

namespace psom {

/// Call part(lo, hi) on ``workers`` contiguous slices of [0, B): slice i is
/// [i B / workers, (i + 1) B / workers), each in its own thread (the calling thread runs the
/// last); once on all of [0, B) for workers <= 1 or fewer than two items per worker (as
/// psom.search.split_batch). The partition depends on B and workers only. An exception in a
/// part is rethrown here after every thread has finished.
template <class Part>
void parallel_slices(index_t B, int workers, Part&& part) {
    if (workers <= 1 || B < 2 * static_cast<index_t>(workers)) {
        part(index_t(0), B);
        return;
    }
    std::vector<std::exception_ptr> errors(workers);
    std::vector<std::thread> threads;
    threads.reserve(workers - 1);
    auto run = [&](int i) {
        try {
            part(i * B / workers, (i + 1) * B / workers);
        } catch (...) {
            errors[i] = std::current_exception();
        }
    };
    for (int i = 0; i + 1 < workers; ++i) threads.emplace_back(run, i);
    run(workers - 1);
    for (auto& t : threads) t.join();
    for (auto& e : errors)
        if (e) std::rethrow_exception(e);
}

}  // namespace psom

#endif  // PSOM_THREADS_HPP
