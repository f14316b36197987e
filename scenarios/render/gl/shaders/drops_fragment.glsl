uniform sampler2D drops;
in vec2 v_uv;
layout(location = 0) out vec4 out_rgba;
void main() { out_rgba = texture(drops, v_uv); }
