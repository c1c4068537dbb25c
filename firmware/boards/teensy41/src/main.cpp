// nmpcm-teensy41-firmware: the NMPCM App on a Teensy 4.1, bare metal, the
// protocol on LPUART6 (pins 0/1, kBaud). Flash the .hex with
// `teensy_loader_cli --mcu=TEENSY41 -w -v nmpcm-teensy41-firmware.hex`.
#include <new>

#include "nmpcm/app/app.hpp"
#include "nmpcm/boards/teensy41/teensy_board.hpp"

namespace {

using nmpcm::app::App;

alignas(App) unsigned char g_app_storage[sizeof(App)];

}  // namespace

int main() {
  auto& board = nmpcm::boards::teensy41::board();
  board.init();
  App* app = new (g_app_storage) App(board);
  app->boot();
  for (;;) {
    app->poll();
    board.set_led(app->armed());
    board.wait_for_work();
  }
}
