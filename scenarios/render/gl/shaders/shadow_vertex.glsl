uniform mat4 light;
uniform mat4 model;
in vec3 in_pos;
void main() { gl_Position = light * model * vec4(in_pos, 1.0); }
