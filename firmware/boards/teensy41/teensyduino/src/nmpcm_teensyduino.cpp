// The one App instance over the TeensyduinoBoard (static storage, no heap, no
// static destructor).
#include "nmpcm_teensyduino.hpp"

#include <new>

#include "nmpcm/app/app.hpp"
#include "teensyduino_board.hpp"

namespace nmpcm::boards::teensy41 {
namespace {
alignas(TeensyduinoBoard) unsigned char g_board_storage[sizeof(TeensyduinoBoard)];
alignas(app::App) unsigned char g_app_storage[sizeof(app::App)];
TeensyduinoBoard* g_board = nullptr;
app::App* g_app = nullptr;
}  // namespace

void teensyduino_setup() {
  g_board = new (g_board_storage) TeensyduinoBoard();
  g_board->begin();
  g_app = new (g_app_storage) app::App(*g_board);
  g_app->boot();
}

void teensyduino_loop() {
  g_app->poll();
  g_board->set_led(g_app->armed());
}

}  // namespace nmpcm::boards::teensy41
