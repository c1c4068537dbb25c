// Uses the heap on purpose: the no-heap check (cmake/no_heap_check.cmake) must reject this
// library (test no_heap.check_rejects_allocators), so a pass of the shipped targets means
// something.
#include <cstdlib>
#include <new>

int* nmpcm_heap_probe_new() {
  return new int(1);
}
void* nmpcm_heap_probe_malloc() {
  return std::malloc(8);
}
