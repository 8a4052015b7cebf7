"use strict";
// Each flip view shows the GPU image; hovering it, clicking it, or pressing F
// (anywhere on the page) shows the other one.
const views = Array.from(document.querySelectorAll(".flip"));
for (const view of views) {
  const img = view.querySelector(".view img"), label = view.querySelector(".shown");
  const src = {GPU: document.getElementById(view.dataset.gpu).src, CPU: document.getElementById(view.dataset.cpu).src};
  let pinned = "GPU", hover = false;
  view.show = () => {
    const shown = (pinned === "GPU") !== hover ? "GPU" : "CPU";
    img.src = src[shown]; img.dataset.shown = shown; label.textContent = shown;
  };
  view.flip = () => { pinned = pinned === "GPU" ? "CPU" : "GPU"; view.show(); };
  const area = view.querySelector(".view");
  area.addEventListener("mouseenter", () => { hover = true; view.show(); });
  area.addEventListener("mouseleave", () => { hover = false; view.show(); });
  area.addEventListener("click", view.flip);
  for (const button of view.querySelectorAll("button")) {
    button.addEventListener("click", () => {
      img.style.width = img.naturalWidth * button.dataset.zoom + "px";
      img.style.height = img.naturalHeight * button.dataset.zoom + "px";
      for (const b of view.querySelectorAll("button")) b.classList.toggle("on", b === button);
    });
  }
  view.show();
}
document.addEventListener("keydown", (event) => {
  if (event.key === "f" || event.key === "F") views.forEach((view) => view.flip());
});
// Record each image's decoded size and place, so that headless checks can read
// them with --dump-dom.
window.addEventListener("load", () => {
  for (const img of document.images) {
    const r = img.getBoundingClientRect();
    img.dataset.natural = img.naturalWidth + "x" + img.naturalHeight;
    img.dataset.rect = [r.left + scrollX, r.top + scrollY, r.width, r.height].map(Math.round).join(",");
  }
  document.body.dataset.loaded = "true";
});
