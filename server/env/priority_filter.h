// The priority filter of paper §2.1.3: of the joint action, keep only the k actions with the
// highest priority, and drop any whose priority is negative.
#ifndef ATCSIM_SERVER_ENV_PRIORITY_FILTER_H_
#define ATCSIM_SERVER_ENV_PRIORITY_FILTER_H_

#include <cstdint>
#include <vector>

namespace atcsim {

// Returns the slots to execute, highest priority first: at most k of the eligible slots whose
// priority is >= 0. Ties go to the lower slot. `eligible` may be null (every slot eligible);
// otherwise slots with eligible[i] == 0 (e.g. aircraft that have left) are ignored.
std::vector<int> PriorityFilter(const float* priorities, const uint8_t* eligible, int num_slots,
                                int k);

// Allocation-free form for the hot path: writes the chosen slots to `out` (capacity >= k) and
// returns how many were chosen.
int PriorityFilterInto(const float* priorities, int stride, const uint8_t* eligible, int num_slots,
                       int k, int* out);

}  // namespace atcsim

#endif  // ATCSIM_SERVER_ENV_PRIORITY_FILTER_H_
