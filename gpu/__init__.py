"""GPU side of phongref: headless OpenGL contexts and the GLSL renderers run on them."""
