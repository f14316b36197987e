uniform mat4 view_proj;
uniform mat4 model;
uniform mat4 view;
in vec3 in_pos;
in vec3 in_nrm;
in vec3 in_col;
in vec2 in_mat;
out vec3 v_world;
out vec3 v_nrm;
out vec3 v_col;
flat out vec2 v_mat;
out float v_z;
#ifdef SATURATION
uniform float saturation;  // a condition's muted colours, per vertex: free per pixel
#endif
void main() {
    vec4 w = model * vec4(in_pos, 1.0);
    v_world = w.xyz;
    v_nrm = mat3(model) * in_nrm;
    v_col = in_col;
#ifdef SATURATION
    v_col = mix(vec3(dot(in_col, vec3(0.299, 0.587, 0.114))), in_col, saturation);
#endif
    v_mat = in_mat;
    v_z = (view * w).z;
    gl_Position = view_proj * w;
}
