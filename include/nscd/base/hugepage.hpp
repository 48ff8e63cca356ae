// Part base: allocation of the sweep's large arrays on transparent huge pages. Thesis:
// none of its own; it serves the iteration of 4.2.4 (the contact rows and bodies it reads).
//
// A contact update reads one ContactRow and two BodyRows at scattered addresses: at 10^6
// disks the 128 MB of rows and 64 MB of bodies span 48 000 4-KiB pages, far more than the
// TLB holds, so a sweep also pays a page walk per few rows, and how much depends on where
// the kernel happened to place each rank's pages (measured: docs/performance.md, the
// paragraph "Huge pages"). Arrays of 2 MiB and more are
// therefore 2-MiB aligned and marked MADV_HUGEPAGE, which the kernel honours in its default
// transparent-huge-page mode ("madvise"); elsewhere the call is a harmless no-op. Smaller
// arrays use the ordinary aligned operator new.
#pragma once
#include <cstddef>
#include <cstdlib>
#include <new>
#include <vector>

#include <sys/mman.h>

namespace nscd {

template <class T>
struct HugePageAllocator {
  using value_type = T;
  static constexpr std::size_t kHuge = std::size_t(2) << 20;

  HugePageAllocator() noexcept = default;
  template <class U>
  HugePageAllocator(const HugePageAllocator<U> &) noexcept {}

  T *allocate(std::size_t n)
  {
    if (n > std::size_t(-1) / sizeof(T)) throw std::bad_array_new_length();
    const std::size_t bytes = n * sizeof(T);
    static const bool off = std::getenv("NSCD_NO_HUGEPAGES") != nullptr;
    if (bytes < kHuge || off) return static_cast<T *>(::operator new(bytes, std::align_val_t(alignof(T))));
    const std::size_t rounded = (bytes + kHuge - 1) / kHuge * kHuge;
    void *p = std::aligned_alloc(kHuge, rounded);
    if (!p) throw std::bad_alloc();
#ifdef MADV_HUGEPAGE
    (void)madvise(p, rounded, MADV_HUGEPAGE);
#endif
    return static_cast<T *>(p);
  }
  void deallocate(T *p, std::size_t n) noexcept
  {
    static const bool off = std::getenv("NSCD_NO_HUGEPAGES") != nullptr;
    if (n * sizeof(T) < kHuge || off) ::operator delete(p, std::align_val_t(alignof(T)));
    else std::free(p);
  }
  template <class U>
  bool operator==(const HugePageAllocator<U> &) const noexcept { return true; }
  template <class U>
  bool operator!=(const HugePageAllocator<U> &) const noexcept { return false; }
};

template <class T>
using HugeVector = std::vector<T, HugePageAllocator<T>>;

} // namespace nscd
