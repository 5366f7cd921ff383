// (placeholder translation unit until the verify module lands)
namespace loopbound::verify_detail { int anchor = 0; }
