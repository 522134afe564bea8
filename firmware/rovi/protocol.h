// protocol.h: include the generated messages.h through this header. avr/io.h defines PING (the
// port G input register) and Arduino.h defines EXTERNAL (analogReference), which collide with
// the spec's names MsgId::PING and ResetCause::EXTERNAL; the macros are set aside while the
// tables are declared. Files that use those two names do not include Arduino.h.
#pragma once
#pragma push_macro("PING")
#pragma push_macro("EXTERNAL")
#undef PING
#undef EXTERNAL
#include "messages.h"
#pragma pop_macro("EXTERNAL")
#pragma pop_macro("PING")
