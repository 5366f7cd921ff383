// (placeholder translation unit until the render module lands)
namespace loopbound::render_detail { int anchor = 0; }
