// The casualty board: cards kept up to date from server-sent events (no library, no CDN).
"use strict";

const token = new URLSearchParams(location.search).get("token");
const auth = token ? "?token=" + encodeURIComponent(token) : "";
const cards = document.getElementById("cards");
const link = document.getElementById("link");
let skew = 0; // server clock minus this browser's, seconds

const ARROWS = { rising: "↑ rising", falling: "↓ falling", steady: "→ steady" };

function text(value, fallback) {
  return value === null || value === undefined ? fallback : String(value);
}

function field(card, name) {
  return card.querySelector("[data-field='" + name + "']");
}

function makeCard(id) {
  const card = document.createElement("section");
  card.className = "card";
  card.id = "casualty-" + id;
  card.dataset.id = id;
  card.innerHTML =
    "<h2></h2><img class='thumb' alt='blurred view of the casualty' hidden>" +
    "<div><span class='rr' data-field='rr'></span> <span class='ci' data-field='ci'></span>" +
    " <span class='unit'>breaths/min, last minute</span></div>" +
    "<div class='status' data-field='status'></div>" +
    "<div class='trend' data-field='trend'></div>" +
    "<div><span class='hr' data-field='hr'></span> <span class='unit'>beats/min, last 10 s</span> " +
    "<span class='unit' data-field='hr_ago'></span></div>" +
    "<dl><dt>breathing</dt><dd data-field='breathing'></dd>" +
    "<dt>distress</dt><dd data-field='distress'></dd>" +
    "<dt>START</dt><dd data-field='triage'></dd>" +
    "<dt>measured</dt><dd data-field='measured'></dd>" +
    "<dt>assessed</dt><dd data-field='ago'></dd></dl>" +
    "<ul class='events' data-field='events'></ul>";
  card.querySelector("h2").textContent = "Casualty " + id;
  cards.appendChild(card);
  return card;
}

function render(c) {
  const card = document.getElementById("casualty-" + c.id) || makeCard(c.id);
  const rr = c.rr_60s_bpm === null ? "–" : String(Math.round(c.rr_60s_bpm));
  field(card, "rr").textContent = rr;
  // every rate with its 90 % interval; an uncertain one (wider than the tolerance) said so
  const ci = c.rr_60s_ci_bpm;
  field(card, "ci").textContent = c.rr_60s_bpm === null || ci === null || ci === undefined
    ? "" : "± " + ci.toFixed(1);
  card.dataset.status = text(c.status, "");
  field(card, "status").textContent = c.status === "uncertain"
    ? "uncertain: the interval is wider than the tolerance" : "";
  field(card, "trend").textContent = text(ARROWS[c.trend], "");
  field(card, "breathing").textContent = c.breathing;
  const distress = c.respiratory_distress;
  field(card, "distress").textContent =
    distress === null ? "unknown" : distress ? "PRESENT" : "absent";
  card.dataset.distress = String(distress);
  field(card, "triage").textContent = c.triage;
  field(card, "measured").textContent =
    c.measured_fraction === null ? "–" : Math.round(100 * c.measured_fraction) + " % of the minute";
  card.dataset.assessed = text(c.assessed_unix, "");
  field(card, "hr").textContent = c.hr_10s_bpm === null || c.hr_10s_bpm === undefined
    ? "–" : String(Math.round(c.hr_10s_bpm));
  card.dataset.hrAssessed = text(c.hr_assessed_unix, "");
  card.dataset.hrReason = text(c.hr_reason, "");
  const list = field(card, "events");
  list.replaceChildren(...c.events.map((e) => {
    const li = document.createElement("li");
    li.textContent = e;
    return li;
  }));
  const img = card.querySelector("img");
  if (c.thumb > 0 && img.dataset.version !== String(c.thumb)) {
    img.dataset.version = String(c.thumb);
    img.src = "api/thumb/" + c.id + ".jpg" + (auth ? auth + "&" : "?") + "v=" + c.thumb;
    img.hidden = false;
  }
}

function tick() {
  const now = Date.now() / 1000 + skew;
  for (const card of cards.children) {
    const t = parseFloat(card.dataset.assessed);
    field(card, "ago").textContent = isNaN(t) ? "not yet" : Math.max(0, Math.round(now - t)) + " s ago";
    const h = parseFloat(card.dataset.hrAssessed);
    const why = card.dataset.hrReason ? " (now: " + card.dataset.hrReason + ")" : "";
    field(card, "hr_ago").textContent =
      (isNaN(h) ? "not measured" : Math.max(0, Math.round(now - h)) + " s ago") + why;
  }
}

function update(data) {
  skew = data.server_unix - Date.now() / 1000;
  data.casualties.forEach(render);
  document.getElementById("empty").hidden = data.casualties.length > 0;
  tick();
}

function connect() {
  const source = new EventSource("api/events" + auth);
  source.onopen = () => { link.textContent = "live"; link.dataset.state = "live"; };
  source.onmessage = (e) => update(JSON.parse(e.data));
  source.onerror = () => { link.textContent = "reconnecting…"; link.dataset.state = "lost"; };
}

connect();
setInterval(tick, 1000);
