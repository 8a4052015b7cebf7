"""The CPU twin broken.frag should have had: the built-in Phong model, with its GLSL files named here."""

from phongref.cpu_ref.programs import Phong


class Broken(Phong):
    name = "broken"
    vertex_shader = "phong.vert"
    fragment_shader = "broken.frag"
