// /ui/submit: paste or upload a scene, set the job's limits, POST /jobs; the API's field errors
// appear beside the fields they name. The editor and the fields are kept (in localStorage too,
// so a reload or the back button loses nothing). A scene with files (meshes, images): pick its
// folder (scene.json loads into the editor; the rest is sent as `files` parts named by their
// path in the folder) or a zip of it (sent as `archive`): POST /jobs as multipart/form-data.
import { api, ApiError, h } from "./common.js";
import { locate } from "./jsonpath.js";

const $ = (id) => document.getElementById(id);
const editor = $("scene");
const FIELDS = ["name", "spp", "time_limit_s", "target_error", "priority"];
const STORE = "paintfarm.submit.";
const EXAMPLE = "/ui/examples/smallpaint.json";
/** The scene file of a picked folder: this name, else its only .json file. */
const SCENE_NAME = "scene.json";
/** What goes with the scene: {kind: "folder", files: [[path, File]]}, {kind: "zip", file}, or null. */
let picked = null;

/** A path inside the picked folder: webkitRelativePath less the folder's own name. */
function inFolder(file) {
  return (file.webkitRelativePath || file.name).split("/").slice(1).join("/") || file.name;
}

async function pickFolder() {
  const all = [...$("folder").files].map((f) => [inFolder(f), f])
    .filter(([path]) => !path.split("/").some((p) => p.startsWith(".")));
  $("folder").value = "";
  if (!all.length) return;
  const top = all.filter(([path]) => !path.includes("/") && path.toLowerCase().endsWith(".json"));
  const scene = top.find(([path]) => path === SCENE_NAME) || (top.length === 1 ? top[0] : null);
  if (scene) {
    editor.value = await scene[1].text();
    save();
  }
  picked = { kind: "folder", files: all.filter((entry) => entry !== scene) };
  showPicked(scene ? `scene: ${scene[0]} (in the editor)` : `no ${SCENE_NAME} in the folder: the editor's scene is sent`);
}

function pickZip() {
  const file = $("archive").files[0];
  $("archive").value = "";
  if (!file) return;
  picked = { kind: "zip", file };
  showPicked(`the zip's ${SCENE_NAME} is the scene (the editor is not sent)`);
}

function showPicked(note) {
  const list = $("files");
  list.replaceChildren();
  $("files-errors").replaceChildren();
  $("clear-files").hidden = picked === null;
  if (!picked) return;
  list.append(h("li.muted", {}, note));
  const names = picked.kind === "zip" ? [picked.file.name] : picked.files.map(([path]) => path);
  for (const n of names) list.append(h("li", {}, h("code", {}, n)));
}

function clearPicked() {
  picked = null;
  showPicked("");
}

function save() {
  localStorage.setItem(STORE + "scene", editor.value);
  for (const f of FIELDS) localStorage.setItem(STORE + f, $(f).value);
}

async function loadExample() {
  const r = await fetch(EXAMPLE);
  editor.value = await r.text();
  save();
}

function clearErrors() {
  $("scene-errors").replaceChildren();
  $("files-errors").replaceChildren();
  editor.classList.remove("has-error");
  document.querySelectorAll(".field").forEach((f) => {
    f.classList.remove("has-error");
    f.querySelector(".field-error").textContent = "";
  });
  $("submit-error").hidden = true;
}

function selectInEditor(path) {
  const at = locate(editor.value, path.replace(/^scene\.?/, ""));
  if (!at) return;
  editor.focus();
  editor.setSelectionRange(at[0], at[1]);
  // Scroll the selection into view: the line's share of the text's height.
  const line = editor.value.slice(0, at[0]).split("\n").length;
  const lines = editor.value.split("\n").length;
  editor.scrollTop = Math.max(0, (line / lines) * editor.scrollHeight - editor.clientHeight / 2);
}

/** Show one "field: rule" beside its form field, or in the list under the editor. */
function showFieldError(field, rule, sppFromForm) {
  if (/^(files|archive)\b/.test(field)) {  // a file sent with the scene
    $("files-errors").append(h("li", { dataset: { field } }, h("code", {}, field), ": ", rule));
    return;
  }
  const key = field === "scene.render.spp" && sppFromForm ? "scene.render.spp" : field;
  const box = document.querySelector(`.field[data-field="${CSS.escape(key)}"]`);
  if (box && (key !== "scene.render.spp" || sppFromForm)) {
    box.classList.add("has-error");
    const msg = box.querySelector(".field-error");
    msg.textContent = msg.textContent ? `${msg.textContent}; ${rule}` : rule;
    return;
  }
  editor.classList.add("has-error");
  const code = h("code", { title: "show in the editor", onclick: () => selectInEditor(field) }, field);
  $("scene-errors").append(h("li", { dataset: { field } }, code, ": ", rule));
}

function numberField(id, errors) {
  const input = $(id);
  if (input.validity.badInput) { errors.push([id === "spp" ? "scene.render.spp" : id, "must be a number"]); return undefined; }
  return input.value === "" ? undefined : Number(input.value);
}

async function submit(event) {
  event.preventDefault();
  clearErrors();
  save();
  const local = [];
  const zip = picked && picked.kind === "zip";
  let scene = null;
  if (!zip) {
    try {
      scene = JSON.parse(editor.value);
    } catch (err) {
      local.push(["scene", `not valid JSON (${err.message})`]);
    }
    if (scene !== null && (typeof scene !== "object" || Array.isArray(scene))) {
      local.push(["scene", "must be a JSON object"]);
    }
  }
  const spp = numberField("spp", local);
  if (zip && spp !== undefined) local.push(["scene.render.spp", "set render.spp in the zip's scene.json (the page cannot edit a zip)"]);
  const body = { scene };
  for (const f of ["time_limit_s", "target_error", "priority"]) {
    const v = numberField(f, local);
    if (v !== undefined) body[f] = v;
  }
  if ($("name").value.trim()) body.name = $("name").value.trim();
  if (local.length) { local.forEach(([f, r]) => showFieldError(f, r, spp !== undefined)); return; }
  // The copy sent carries the form's spp; the editor keeps what was typed.
  if (spp !== undefined && !zip) body.scene = { ...scene, render: { ...(scene.render || {}), spp } };
  let options = { json: body };
  if (picked) {  // multipart: the options as form fields, the scene and its files as parts
    const form = new FormData();
    for (const [k, v] of Object.entries(body)) if (k !== "scene") form.append(k, String(v));
    if (zip) form.append("archive", picked.file, picked.file.name);
    else {
      form.append("scene", new Blob([JSON.stringify(body.scene)], { type: "application/json" }), SCENE_NAME);
      for (const [path, file] of picked.files) form.append("files", file, path);
    }
    options = { method: "POST", body: form };
  }

  $("submit").disabled = true;
  try {
    const job = await api("/jobs", options);
    location.assign(`/ui/jobs/${encodeURIComponent(job.id)}`);
  } catch (err) {
    if (err instanceof ApiError && err.detail.length) {
      err.detail.forEach(({ field, rule }) => showFieldError(field, rule, spp !== undefined));
    } else {
      $("submit-error").hidden = false;
      $("submit-error").textContent = String(err.message || err);
    }
  } finally {
    $("submit").disabled = false;
  }
}

$("form").addEventListener("submit", submit);
editor.addEventListener("input", save);
for (const f of FIELDS) $(f).addEventListener("input", save);
editor.addEventListener("keydown", (e) => {  // Tab indents instead of leaving the editor
  if (e.key !== "Tab" || e.shiftKey) return;
  e.preventDefault();
  editor.setRangeText("  ", editor.selectionStart, editor.selectionEnd, "end");
  save();
});
$("example").addEventListener("click", loadExample);
$("folder").addEventListener("change", pickFolder);
$("archive").addEventListener("change", pickZip);
$("clear-files").addEventListener("click", clearPicked);
$("upload").addEventListener("change", async () => {
  const file = $("upload").files[0];
  if (!file) return;
  editor.value = await file.text();
  $("upload").value = "";
  save();
});

for (const f of FIELDS) $(f).value = localStorage.getItem(STORE + f) || "";
const kept = localStorage.getItem(STORE + "scene");
if (kept) editor.value = kept;
else await loadExample();
