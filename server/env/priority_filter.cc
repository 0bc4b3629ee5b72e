#include "server/env/priority_filter.h"

namespace atcsim {

int PriorityFilterInto(const float* priorities, int stride, const uint8_t* eligible, int num_slots,
                       int k, int* out) {
  if (k == 1) {
    // The default k, as a running arg-max with selects: random priorities would mispredict the
    // general insertion's branches half the time.
    int best = -1;
    float best_p = 0.0f;
    for (int i = 0; i < num_slots; ++i) {
      const float p = priorities[static_cast<long>(i) * stride];
      // Strict >: the lower slot keeps a tie. p >= 0 is false for NaN.
      const bool take =
          (eligible == nullptr || eligible[i] != 0) & (p >= 0.0f) & ((best < 0) | (p > best_p));
      best = take ? i : best;
      best_p = take ? p : best_p;
    }
    if (best < 0) return 0;
    out[0] = best;
    return 1;
  }
  int chosen = 0;
  for (int i = 0; i < num_slots; ++i) {
    if (eligible != nullptr && !eligible[i]) continue;
    const float p = priorities[static_cast<long>(i) * stride];
    if (!(p >= 0.0f)) continue;
    // Insertion into the descending list; strict > keeps the lower slot ahead on ties.
    int pos = chosen;
    while (pos > 0 && p > priorities[static_cast<long>(out[pos - 1]) * stride]) --pos;
    if (pos >= k) continue;
    const int last = chosen < k ? chosen : k - 1;
    for (int m = last; m > pos; --m) out[m] = out[m - 1];
    out[pos] = i;
    if (chosen < k) ++chosen;
  }
  return chosen;
}

std::vector<int> PriorityFilter(const float* priorities, const uint8_t* eligible, int num_slots,
                                int k) {
  std::vector<int> out(k > 0 ? k : 0);
  if (k <= 0) return out;
  out.resize(PriorityFilterInto(priorities, 1, eligible, num_slots, k, out.data()));
  return out;
}

}  // namespace atcsim
