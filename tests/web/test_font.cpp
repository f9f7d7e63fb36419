// The 5x7 frame font: every printable ASCII character has a glyph of its own, and a caption is
// drawn as it is written (upper case stays upper case), glyph pixels where the bitmap puts them.
#include "web/render/font5x7.h"
#include "web/render/render.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <map>
#include <string>
#include <vector>

namespace kneesim::web {
namespace {

using Bitmap = std::array<uint8_t, kGlyphHeight>;

std::string Hex(char32_t c) {
  char buf[16];
  std::snprintf(buf, sizeof buf, "U+%04X", static_cast<unsigned>(c));
  return buf;
}

TEST(Font, EveryPrintableAsciiCharacterHasItsOwnGlyph) {
  std::map<Bitmap, char32_t> seen;
  for (char32_t c = 0x20; c <= 0x7E; ++c) {
    EXPECT_TRUE(HasGlyph(c)) << Hex(c);
    const Bitmap g = Glyph(c);
    for (uint8_t row : g) EXPECT_EQ(row >> kGlyphWidth, 0) << Hex(c) << ": wider than 5 columns";
    const bool blank = std::all_of(g.begin(), g.end(), [](uint8_t r) { return r == 0; });
    EXPECT_EQ(blank, c == U' ') << Hex(c);
    const auto [it, fresh] = seen.emplace(g, c);
    EXPECT_TRUE(fresh) << Hex(c) << " looks like " << Hex(it->second);
  }
  EXPECT_TRUE(HasGlyph(U'\u00B0'));  // degree sign
  // Anything else is a box that no character shares.
  EXPECT_FALSE(HasGlyph(U'\u00E9'));
  EXPECT_EQ(seen.count(Glyph(U'\u00E9')), 0u);
  EXPECT_EQ(Glyph(U'\u00E9'), Glyph(U'\uFFFD'));
}

TEST(Font, UpperAndLowerCaseDiffer) {
  for (char c = 'a'; c <= 'z'; ++c) EXPECT_NE(Glyph(c), Glyph(c - 'a' + 'A')) << c;
  // The bitmap of 'S' as drawn, bit 4 the leftmost column.
  EXPECT_EQ(Glyph(U'S'), (Bitmap{0b01111, 0b10000, 0b10000, 0b01110, 0b00001, 0b00001, 0b11110}));
}

TEST(Font, GlyphCodesDecodesUtf8) {
  EXPECT_EQ(GlyphCodes("S1_t3"), U"S1_t3");
  EXPECT_EQ(GlyphCodes("67.8\xC2\xB0"), U"67.8\u00B0");  // one glyph for the two-byte degree sign
  EXPECT_EQ(GlyphCodes("a\xE2\x82\xAC"), U"a\u20AC");
  EXPECT_EQ(GlyphCodes("a\xFF" "b"), U"a\uFFFD" "b");    // not UTF-8: one box per bad byte
  EXPECT_EQ(GlyphCodes("a\xC2"), U"a\uFFFD");            // truncated sequence
  EXPECT_EQ(GlyphCodes("\xC0\xAF"), U"\uFFFD\uFFFD");    // overlong encoding of '/'
  EXPECT_EQ(GlyphCodes(""), U"");
}

// A scene with nothing in the top-right corner, where the caption goes.
FrameScene EmptyScene() {
  FrameScene sc;
  sc.pose.stance_ankle = {0.0, 0.08};
  sc.pose.hip = {0.1, 0.9};
  sc.pose.trunk_top = {0.12, 1.4};
  sc.pose.knee = {0.3, 0.55};
  sc.pose.ankle = {0.2, 0.12};
  sc.pose.heel = {0.15, 0.06};
  sc.pose.ball = {0.32, 0.053};
  sc.pose.toe = {0.38, 0.05};
  sc.view = {-0.5, 1.0, -0.08, 1.5};
  return sc;
}

bool Dark(const Image& img, int x, int y) {
  const auto p = img.Rgb(x, y);
  return p[0] + p[1] + p[2] < 3 * 100;  // text is Palette::kText on a light panel
}

TEST(Font, CaptionIsDrawnInUpperCaseWhereTheBitmapPutsIt) {
  const std::string caption = "S1_steady_100_t3";
  FrameRenderer r;
  FrameScene sc = EmptyScene();
  const int w = 640, h = 360;
  const std::vector<uint8_t> without = r.Render(sc, w, h).rgba;
  sc.caption = caption;
  const Image& img = r.Render(sc, w, h);

  // The caption's text: pixels dark with the caption and not without it.
  int x0 = w, y0 = h, x1 = -1, y1 = -1;
  long dark = 0;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const size_t k = (static_cast<size_t>(y) * w + x) * 4;
      const bool was_dark = without[k] + without[k + 1] + without[k + 2] < 3 * 100;
      if (!Dark(img, x, y) || was_dark) continue;
      ++dark;
      x0 = std::min(x0, x), y0 = std::min(y0, y), x1 = std::max(x1, x), y1 = std::max(y1, y);
    }
  ASSERT_GT(dark, 0) << "no caption drawn";
  // 'S' lights row 0 and '_' row 6, so the text's box is 7 font pixels high.
  const int height_px = y1 - y0 + 1;
  ASSERT_EQ(height_px % kGlyphHeight, 0) << height_px;
  const int scale = height_px / kGlyphHeight;
  EXPECT_EQ(scale, 2);  // 640x360 draws text at 2 px per font pixel
  const int n = static_cast<int>(caption.size());
  EXPECT_EQ(x1 - x0 + 1, (n * kGlyphAdvance - 1) * scale);  // 'S' lights column 0, '3' column 4
  EXPECT_GT(x0, w / 2) << "caption not at the right";
  EXPECT_LT(y1, h / 4) << "caption not at the top";

  // Every font pixel of every glyph, sampled at its centre; and no dark pixel elsewhere.
  long lit_bits = 0;
  std::vector<std::vector<bool>> cells(n);
  for (int i = 0; i < n; ++i) {
    const Bitmap g = Glyph(static_cast<char32_t>(caption[i]));
    for (int row = 0; row < kGlyphHeight; ++row)
      for (int col = 0; col < kGlyphWidth; ++col) {
        const bool on = g[row] & (1u << (kGlyphWidth - 1 - col));
        lit_bits += on;
        const int px = x0 + (i * kGlyphAdvance + col) * scale + scale / 2, py = y0 + row * scale + scale / 2;
        const bool drawn = Dark(img, px, py);
        cells[i].push_back(drawn);
        EXPECT_EQ(drawn, on) << "'" << caption[i] << "' (character " << i << ") row " << row << " column " << col;
      }
  }
  EXPECT_EQ(dark, lit_bits * scale * scale);
  // 'S' (character 0) and 's' (character 3) look different in the frame.
  EXPECT_NE(cells[0], cells[3]);
}

}  // namespace
}  // namespace kneesim::web
