// hydrofdi dashboard entry point: tabs and the three views.

import { LiveView } from "./live.js";
import { RecordedView } from "./recorded.js";
import { ScenarioView } from "./scenarios.js";
import { RigsView } from "./rigs.js";
import { setFrameKeys } from "./ring.js";
import { api, channelName, errorText, $ } from "./util.js";

const VIEWS = ["live", "recorded", "scenarios", "rigs"];

// The sticky banner sits just under the sticky top bar, whose height changes when it wraps.
const topbar = $(".topbar");
const keepTopbarHeight = () => document.documentElement.style.setProperty("--topbar-h", `${topbar.offsetHeight}px`);
keepTopbarHeight();
if ("ResizeObserver" in window) new ResizeObserver(keepTopbarHeight).observe(topbar);
const live = new LiveView();
const recorded = new RecordedView();
const rigs = new RigsView();
const scenarios = new ScenarioView({
  onStarted: async (stream) => {
    showView("live");
    await live.refreshStreams(stream.id);
    if (String(live.streamId) !== String(stream.id)) await live.select(stream.id);
  },
});

function showView(name) {
  if (!VIEWS.includes(name)) name = "live";
  for (const v of VIEWS) {
    const tab = $(`#tab-${v}`), panel = $(`#view-${v}`);
    const on = v === name;
    tab.setAttribute("aria-selected", String(on));
    tab.tabIndex = on ? 0 : -1;
    panel.hidden = !on;
  }
  live.show(name === "live");
  recorded.show(name === "recorded");
  rigs.show(name === "rigs");
  if (location.hash !== `#${name}`) history.replaceState(null, "", `#${name}`);
}

const tabs = [...document.querySelectorAll('[role="tab"]')];
for (const tab of tabs) {
  tab.addEventListener("click", () => showView(tab.dataset.view));
  tab.addEventListener("keydown", (e) => {
    const i = tabs.indexOf(tab);
    let j = null;
    if (e.key === "ArrowRight") j = (i + 1) % tabs.length;
    else if (e.key === "ArrowLeft") j = (i - 1 + tabs.length) % tabs.length;
    else if (e.key === "Home") j = 0;
    else if (e.key === "End") j = tabs.length - 1;
    if (j !== null) { e.preventDefault(); tabs[j].focus(); showView(tabs[j].dataset.view); }
  });
}
window.addEventListener("hashchange", () => showView(location.hash.slice(1)));

showView(location.hash.slice(1) || "live");
window.hydrofdi = { live, recorded, scenarios, rigs, showView, channelName };
// The server's tables (detectors, presets, frame keys, units) come first: the
// menus and the chart columns are built from them.
api("GET", "/api/vocabulary").then((vocabulary) => {
  setFrameKeys(vocabulary.frame_keys);
  live.setVocabulary(vocabulary);
  recorded.setVocabulary(vocabulary);
  return live.init();
}).catch((err) => live.showProblem(`Cannot load the server's vocabulary: ${errorText(err)}`));
scenarios.init();
