// json.cpp: a small recursive-descent JSON reader (see json.h).
#include "json.h"
#include <stdexcept>

namespace {

struct Parser {
  explicit Parser(const std::string& text) : s(text), i(0) {}
  const std::string& s;
  size_t i;

  void ws() {
    while (i < s.size() && (s[i] == ' ' || s[i] == '\n' || s[i] == '\r' || s[i] == '\t')) i++;
  }
  [[noreturn]] void fail(const char* what) { throw std::runtime_error(std::string("json: ") + what + " at " + std::to_string(i)); }
  void expect(char c) {
    ws();
    if (i >= s.size() || s[i] != c) fail("unexpected character");
    i++;
  }
  std::string string() {
    expect('"');
    std::string out;
    while (i < s.size() && s[i] != '"') {
      if (s[i] == '\\') {
        i++;
        if (i >= s.size()) fail("bad escape");
        char e = s[i];
        if (e == 'n') out += '\n';
        else if (e == 't') out += '\t';
        else if (e == 'u') {
          if (i + 4 >= s.size()) fail("bad \\u escape");
          out += (char)std::stoi(s.substr(i + 1, 4), nullptr, 16);
          i += 4;
        } else out += e;
        i++;
      } else {
        out += s[i++];
      }
    }
    if (i >= s.size()) fail("unterminated string");
    i++;
    return out;
  }
  Json value() {
    ws();
    if (i >= s.size()) fail("unexpected end");
    Json j;
    char c = s[i];
    if (c == '{') {
      j.kind = Json::OBJ;
      i++;
      ws();
      if (s[i] == '}') { i++; return j; }
      for (;;) {
        std::string k = string();
        expect(':');
        j.obj[k] = value();
        ws();
        if (s[i] == ',') { i++; continue; }
        expect('}');
        return j;
      }
    }
    if (c == '[') {
      j.kind = Json::ARR;
      i++;
      ws();
      if (s[i] == ']') { i++; return j; }
      for (;;) {
        j.arr.push_back(value());
        ws();
        if (s[i] == ',') { i++; continue; }
        expect(']');
        return j;
      }
    }
    if (c == '"') {
      j.kind = Json::STR;
      j.str = string();
      return j;
    }
    if (s.compare(i, 4, "true") == 0) { i += 4; j.kind = Json::BOOL; j.b = true; return j; }
    if (s.compare(i, 5, "false") == 0) { i += 5; j.kind = Json::BOOL; return j; }
    if (s.compare(i, 4, "null") == 0) { i += 4; return j; }
    size_t used = 0;
    j.kind = Json::NUM;
    j.num = std::stod(s.substr(i, 40), &used);
    if (!used) fail("bad number");
    i += used;
    return j;
  }
};

}  // namespace

Json json_parse(const std::string& text) {
  Parser p(text);
  Json j = p.value();
  p.ws();
  if (p.i != text.size()) p.fail("trailing data");
  return j;
}

std::vector<uint8_t> from_hex(const std::string& hex) {
  if (hex.size() % 2) throw std::runtime_error("odd hex length");
  std::vector<uint8_t> out;
  for (size_t i = 0; i < hex.size(); i += 2) out.push_back((uint8_t)std::stoi(hex.substr(i, 2), nullptr, 16));
  return out;
}
