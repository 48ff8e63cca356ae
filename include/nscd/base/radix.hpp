// Part base: LSD radix sort of (64-bit key, payload) records by key, for the warm start
// (the impulses of the previous step as the first iterate of thesis 4.2.4, found by
// contact key). Stable, 11-bit digits; a digit that is the same for every record costs
// one histogram pass and no scatter. The contact keys (gid_i << 32 | gid_j, ids below
// 2^20..2^24) have 4-5 live digits, so sorting the 10^6 impulses of a step costs 4-5
// streaming passes instead of std::sort's n log n compares (timings in
// docs/performance.md, "What did not scale").
#pragma once
#include <algorithm>
#include <array>
#include <cstdint>
#include <vector>

namespace nscd {

// Sorts a by .key; tmp is scratch (resized, reusable across calls to avoid page faults).
template <class Rec>
void radix_sort_by_key(std::vector<Rec> &a, std::vector<Rec> &tmp)
{
  const size_t n = a.size();
  if (n < 2) return;
  if (n < 1024) {  // the histograms would cost more than a comparison sort
    std::stable_sort(a.begin(), a.end(), [](const Rec &x, const Rec &y) { return x.key < y.key; });
    return;
  }
  tmp.resize(n);
  // 11-bit digits: 2048 buckets keep the scatter's write streams in cache and TLB (why not
  // 16: docs/performance.md); all six histograms in one pass.
  constexpr int kBits = 11, kDigits = 6;
  constexpr std::uint64_t kMask = (1u << kBits) - 1;
  std::vector<std::array<std::uint32_t, 1u << kBits>> hist(kDigits);
  for (auto &h : hist) h.fill(0);
  for (size_t i = 0; i < n; ++i) {
    const std::uint64_t k = a[i].key;
    for (int d = 0; d < kDigits; ++d) hist[d][(k >> (kBits * d)) & kMask]++;
  }
  Rec *src = a.data(), *dst = tmp.data();
  for (int d = 0; d < kDigits; ++d) {
    std::array<std::uint32_t, 1u << kBits> &h = hist[d];
    const std::uint64_t first = (src[0].key >> (kBits * d)) & kMask;
    if (h[first] == n) continue;  // one value of this digit: already in order
    std::uint32_t sum = 0;
    for (std::uint32_t &c : h) {
      const std::uint32_t t = c;
      c = sum;
      sum += t;
    }
    const int shift = kBits * d;
    for (size_t i = 0; i < n; ++i) dst[h[(src[i].key >> shift) & kMask]++] = src[i];
    std::swap(src, dst);
  }
  if (src != a.data()) a.swap(tmp);
}

} // namespace nscd
