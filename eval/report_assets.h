// Scripts an HTML report writes beside its index.html, embedded at build time
// (cmake/EmbedReportAssets.cmake): the vendored three.js (third_party/three,
// MIT) and the report's own viewer (eval/report_viewer.js).
#pragma once

namespace tulip {

extern const char* const kThreeJs;
extern const char* const kReportViewerJs;

}  // namespace tulip
