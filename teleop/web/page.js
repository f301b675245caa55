// Teleop page script (inserted into viser's page by teleop.web.gateway).
// Captures held keys before viser's camera sees them, sends them over the control
// socket with sequence numbers, releases every key when the page loses focus or
// visibility, and draws the action buttons and the control role.
(() => {
  "use strict";
  const KEYS = {
    arrowup: "up", arrowdown: "down", arrowleft: "left", arrowright: "right",
    " ": "space", escape: "esc", "=": "=", "+": "+", "-": "-",
    enter: "enter", backspace: "backspace", delete: "delete",
  };
  const TOKENS = new Set([
    "w", "s", "a", "d", "q", "e", "up", "down", "left", "right", "z", "x",
    "g", "h", "c", "f", "space", "p", "=", "+", "-", "r", "esc",
    "enter", "backspace", "delete",
  ]);
  const ACTIONS = [
    ["home", "Home (H)"], ["gripper", "Gripper (G)"], ["switch_controller", "QP / DLS (C)"],
    ["switch_frame", "Frame (F)"], ["pause", "Pause (Space)"],
    ["episode_success", "Episode: success (Enter)"], ["episode_failure", "failure (Bksp)"],
    ["episode_discard", "discard (Del)"], ["quit", "Quit"],
  ];
  const held = new Set();
  let pressed = [];
  let role = "connecting";

  const token = (e) => {
    const k = e.key.toLowerCase();
    const t = KEYS[k] || k;
    return TOKENS.has(t) ? t : null;
  };
  const typing = (e) => {
    const el = e.target;
    return el && (el.isContentEditable || ["INPUT", "TEXTAREA", "SELECT"].includes(el.tagName));
  };

  // The control socket lives in a worker: its 50 ms heartbeat keeps going while the
  // page's main thread is busy rendering, so only a stalled network or a closed page
  // stops it (the server treats 150 ms of silence as a stall and brakes).
  const WORKER = `
    let ws = null, seq = 0, held = [], url = "", role = "";
    const send = (msg) => {
      if (ws && ws.readyState === WebSocket.OPEN) {
        seq += 1;
        ws.send(JSON.stringify(Object.assign({ seq }, msg)));
      }
    };
    const connect = () => {
      ws = new WebSocket(url);
      ws.onopen = () => send({ type: "claim" });
      ws.onmessage = (ev) => {
        const msg = JSON.parse(ev.data);
        if (msg.type === "role") role = msg.role;
        postMessage(msg);
      };
      ws.onclose = () => {
        held = [];
        role = "disconnected";
        postMessage({ type: "role", role });
        setTimeout(connect, 1000);
      };
    };
    onmessage = (ev) => {
      const msg = ev.data;
      if (msg.type === "start") { url = msg.url; connect(); return; }
      if (msg.type === "keys") held = msg.held;
      if (msg.type === "release") held = [];
      send(msg);
    };
    setInterval(() => { if (role === "control") send({ type: "keys", held, pressed: [] }); }, 50);
  `;
  const worker = new Worker(URL.createObjectURL(new Blob([WORKER], { type: "text/javascript" })));
  worker.onmessage = (ev) => { if (ev.data.type === "role") setRole(ev.data.role); };
  const send = (msg) => worker.postMessage(msg);
  const sendKeys = () => {
    send({ type: "keys", held: [...held], pressed });
    pressed = [];
  };
  const releaseAll = () => {
    held.clear();
    pressed = [];
    send({ type: "release" });
  };

  const onKey = (down) => (e) => {
    if (typing(e)) return;
    const t = token(e);
    if (t === null) return;
    // Ours, not the camera's: viser's WASD/QE camera keys never see it.
    e.preventDefault();
    e.stopImmediatePropagation();
    if (down) {
      if (!held.has(t)) pressed.push(t);
      held.add(t);
    } else {
      held.delete(t);
    }
    sendKeys();
  };
  window.addEventListener("keydown", onKey(true), true);
  window.addEventListener("keyup", onKey(false), true);
  window.addEventListener("blur", releaseAll);
  window.addEventListener("pagehide", releaseAll);
  document.addEventListener("visibilitychange", () => {
    if (document.visibilityState !== "visible") releaseAll();
  });
  const connect = () => {
    const proto = location.protocol === "https:" ? "wss" : "ws";
    const q = new URLSearchParams(location.search).get("token");
    const url = `${proto}://${location.host}/teleop/control` +
      (q ? `?token=${encodeURIComponent(q)}` : "");
    send({ type: "start", url });
  };

  // Overlay: role and action buttons (the HUD numbers are in viser's panel).
  let roleEl = null;
  let claimEl = null;
  const setRole = (r) => {
    role = r;
    if (!roleEl) return;
    const text = {
      control: "You control the arm: keys W/S A/D Q/E, arrows, Z/X",
      watch: "Watching: another page controls the arm",
      free: "Nobody controls the arm",
      disconnected: "Disconnected from the robot server",
      connecting: "Connecting...",
    }[r] || r;
    roleEl.textContent = text;
    roleEl.dataset.role = r;
    claimEl.style.display = r === "free" ? "" : "none";
  };
  const button = (label, onClick) => {
    const b = document.createElement("button");
    b.textContent = label;
    b.tabIndex = -1;
    b.style.cssText = "margin:2px;padding:4px 8px;font:12px sans-serif;cursor:pointer";
    b.addEventListener("mousedown", (e) => e.preventDefault());
    b.addEventListener("click", onClick);
    return b;
  };
  const overlay = () => {
    const box = document.createElement("div");
    box.id = "teleop-overlay";
    box.style.cssText = "position:fixed;left:8px;bottom:8px;z-index:10000;" +
      "background:rgba(255,255,255,0.85);border-radius:6px;padding:6px;font:12px sans-serif";
    roleEl = document.createElement("div");
    roleEl.id = "teleop-role";
    roleEl.style.cssText = "margin:2px 2px 4px;font-weight:bold";
    box.appendChild(roleEl);
    for (const [name, label] of ACTIONS) {
      const b = button(label, () => send({ type: "action", name }));
      b.dataset.action = name;
      box.appendChild(b);
    }
    claimEl = button("Take control", () => send({ type: "claim" }));
    claimEl.id = "teleop-claim";
    box.appendChild(claimEl);
    document.body.appendChild(box);
    setRole(role);
  };
  if (document.readyState === "loading") {
    document.addEventListener("DOMContentLoaded", overlay);
  } else {
    overlay();
  }
  connect();
})();
