// nmpcm-m7-firmware.elf: the NMPCM App on QEMU mps2-an500, speaking the
// protocol on UART0. Run (docs/boards.md):
//   qemu-system-arm -M mps2-an500 -cpu cortex-m7 -nographic -monitor none
//     -icount shift=0 -serial pty -kernel nmpcm-m7-firmware.elf
// The one App instance and its board live here, nowhere else. They are built
// with placement new in static storage: no heap, and no static destructor to
// register (the firmware never exits).
#include <new>

#include "nmpcm/app/app.hpp"
#include "nmpcm/boards/qemu_m7/qemu_board.hpp"

namespace {

using nmpcm::app::App;
using nmpcm::boards::qemu_m7::QemuBoard;

alignas(QemuBoard) unsigned char g_board_storage[sizeof(QemuBoard)];
alignas(App) unsigned char g_app_storage[sizeof(App)];

}  // namespace

int main() {
  QemuBoard* board = new (g_board_storage) QemuBoard();
  App* app = new (g_app_storage) App(*board);
  board->init();
  app->boot();
  for (;;) {
    app->poll();
    board->wait_for_work();
  }
}
