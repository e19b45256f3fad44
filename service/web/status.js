// The status page of `merge23d serve` (docs/service.md): sessions with their last run, jobs with
// live progress, submit and cancel through the service's own API. The page itself holds no data:
// everything comes from the API and is put in the page as text (textContent, attributes), never as
// HTML. With a token the API calls send it as a bearer header; it is also kept in a same-site
// cookie so that links (a report, a log, an artifact) open in the browser.
'use strict';

const kPollMs = 1000;
const kTokenKey = 'm23_token';
const page = {
  token: sessionStorage.getItem(kTokenKey) || '',
  jobRows: new Map(),      // job id -> {row, cells}
  artifacts: new Map(),    // finished job id -> its artifact paths (fetched once)
  sessions: [],
  timer: null,
};

function $(id) { return document.getElementById(id); }

// An element with text children (strings) or element children; props set as attributes.
function el(tag, props, ...children) {
  const node = document.createElement(tag);
  for (const [key, value] of Object.entries(props || {})) {
    if (value !== undefined && value !== null) node.setAttribute(key, String(value));
  }
  for (const child of children) {
    if (child === null || child === undefined) continue;
    node.append(typeof child === 'string' ? document.createTextNode(child) : child);
  }
  return node;
}

function showError(message) {
  const box = $('error');
  box.textContent = message || '';
  box.hidden = !message;
}

async function api(method, path, body) {
  const headers = {};
  if (page.token) headers['Authorization'] = 'Bearer ' + page.token;
  const init = {method, headers};
  if (body !== undefined) {
    headers['Content-Type'] = 'application/json';
    init.body = JSON.stringify(body);
  }
  const response = await fetch(path, init);
  let json = null;
  try {
    json = await response.json();
  } catch (e) {
    json = null;
  }
  if (!response.ok) {
    const error = new Error((json && json.error) || (response.status + ' ' + response.statusText));
    error.status = response.status;
    throw error;
  }
  return json;
}

function useToken(token) {
  page.token = token;
  sessionStorage.setItem(kTokenKey, token);
  document.cookie = kTokenKey + '=' + encodeURIComponent(token) + '; path=/; SameSite=Strict';
}

function askForToken(why) {
  $('token-form').hidden = false;
  showError(why);
}

function isFinished(state) {
  return state === 'succeeded' || state === 'failed' || state === 'cancelled';
}

function artifactUrl(jobId, path) {
  return '/jobs/' + jobId + '/artifacts/' + path.split('/').map(encodeURIComponent).join('/');
}

// The artifact paths of a finished job, fetched once.
async function artifactsOf(jobId) {
  if (page.artifacts.has(jobId)) return page.artifacts.get(jobId);
  const listing = await api('GET', '/jobs/' + jobId + '/artifacts');
  const paths = (listing.artifacts || []).map((a) => a.path);
  page.artifacts.set(jobId, paths);
  return paths;
}

function reportOf(paths) {
  return paths.find((p) => p === 'report/report.html') || paths.find((p) => p.endsWith('report.html'));
}

function thumbnailOf(paths) {
  return paths.find((p) => p.endsWith('enhanced_shaded.png')) || paths.find((p) => p.endsWith('_albedo.png')) ||
      paths.find((p) => p.endsWith('.png'));
}

// The fraction is the service's (steps done over steps, 1 once succeeded); the label the step under way.
function progressCell(job) {
  const p = job.progress || {};
  const bar = el('progress', {max: 1, value: p.fraction || 0});
  const label = p.count ? (p.step + ' ' + p.index + '/' + p.count) : (job.state === 'queued' ? 'waiting' : '');
  return [bar, el('span', {class: 'step'}, label)];
}

async function cancelJob(jobId, button) {
  button.disabled = true;
  try {
    await api('DELETE', '/jobs/' + jobId);
    showError('');
  } catch (error) {
    showError('cancel job ' + jobId + ': ' + error.message);
    button.disabled = false;
  }
  refresh();
}

function linksFor(job, paths) {
  const links = [el('a', {href: '/jobs/' + job.id + '/log'}, 'log'),
                 el('a', {href: '/jobs/' + job.id + '/artifacts'}, 'artifacts')];
  const report = paths ? reportOf(paths) : undefined;
  if (report) links.push(el('a', {href: artifactUrl(job.id, report), class: 'report'}, 'report'));
  return links;
}

// Updates job rows in place (a row and its cancel button live as long as the job is listed).
async function renderJobs(jobs) {
  const body = $('jobs').tBodies[0];
  const seen = new Set();
  for (const job of jobs) {
    seen.add(job.id);
    let entry = page.jobRows.get(job.id);
    if (!entry) {
      const cells = {};
      for (const name of ['id', 'session', 'state', 'progress', 'attempts', 'created', 'message', 'links', 'action'])
        cells[name] = el('td', {class: name});
      const row = el('tr', {'data-job': job.id}, ...Object.values(cells));
      cells.id.textContent = String(job.id);
      cells.session.textContent = job.session;
      cells.created.textContent = job.created_time || '';
      entry = {row, cells, signature: ''};
      page.jobRows.set(job.id, entry);
      body.prepend(row);  // newest first
    }
    const signature = JSON.stringify([job.state, job.progress, job.attempts, job.message, job.cancel_requested]);
    if (signature === entry.signature) continue;
    entry.signature = signature;
    const {row, cells} = entry;
    row.className = job.state;
    cells.state.textContent = job.state + (job.cancel_requested && !isFinished(job.state) ? ' (cancelling)' : '');
    cells.progress.replaceChildren(...progressCell(job));
    cells.attempts.textContent = String(job.attempts || 0);
    cells.message.textContent = job.message || '';
    let paths = null;
    if (job.state === 'succeeded') {
      try {
        paths = await artifactsOf(job.id);
      } catch (error) {
        paths = null;
      }
    }
    cells.links.replaceChildren(...linksFor(job, paths));
    if (isFinished(job.state)) {
      cells.action.replaceChildren();
    } else if (!cells.action.firstChild) {
      const button = el('button', {type: 'button', class: 'cancel'}, 'Cancel');
      button.addEventListener('click', () => cancelJob(job.id, button));
      cells.action.append(button);
    }
  }
  for (const [id, entry] of page.jobRows) {
    if (!seen.has(id)) {
      entry.row.remove();
      page.jobRows.delete(id);
    }
  }
}

async function renderSessions(sessions, jobs) {
  const latest = new Map();  // session -> its newest job
  for (const job of jobs) {
    const known = latest.get(job.session);
    if (!known || job.id > known.id) latest.set(job.session, job);
  }
  // What each row shows, as plain data: the rows (and their thumbnails, which load as soon as an
  // img is made) are rebuilt only when it changes.
  const shown = [];
  for (const name of sessions) {
    const job = latest.get(name);
    const row = {name, job: job ? job.id : null, image: null, report: null,
                 last: job ? ('job ' + job.id + ': ' + job.state + (job.finished_time ? ' ' + job.finished_time : '')) :
                             'never run here'};
    if (job && job.state === 'succeeded') {
      try {
        const paths = await artifactsOf(job.id);
        row.image = thumbnailOf(paths) || null;
        row.report = reportOf(paths) || null;
      } catch (error) {
        row.report = null;
      }
    }
    shown.push(row);
  }
  const signature = JSON.stringify(shown);
  const body = $('sessions').tBodies[0];
  if (body.dataset.signature !== signature) {
    body.dataset.signature = signature;
    body.replaceChildren(...shown.map((r) => el(
        'tr', {'data-session': r.name},
        el('td', {}, r.image ? el('img', {class: 'thumb', src: artifactUrl(r.job, r.image), alt: r.name}) : null),
        el('td', {}, r.name), el('td', {}, r.last),
        el('td', {}, r.report ? el('a', {href: artifactUrl(r.job, r.report), class: 'report'}, 'report of job ' + r.job) :
                                null))));
  }
  const select = $('session');
  if (JSON.stringify(sessions) !== JSON.stringify(page.sessions)) {
    const chosen = select.value;
    select.replaceChildren(...sessions.map((s) => el('option', {value: s}, s)));
    if (sessions.includes(chosen)) select.value = chosen;
    page.sessions = sessions;
  }
}

async function refresh() {
  clearTimeout(page.timer);
  try {
    const [info, jobs, sessions] = await Promise.all([api('GET', '/info'), api('GET', '/jobs'), api('GET', '/sessions')]);
    $('about').textContent = 'Sessions under ' + info.root + '; ' + info.workers + ' worker(s), executor ' +
        info.executor + '. JSON: /jobs, /sessions.';
    $('token-form').hidden = true;
    await renderJobs(jobs.jobs || []);
    await renderSessions(sessions.sessions || [], jobs.jobs || []);
    if ($('error').dataset.kind === 'poll') showError('');
  } catch (error) {
    if (error.status === 401) {
      askForToken(page.token ? 'the token was refused' : '');
      return;  // polling resumes once a token is given
    }
    showError('cannot reach the service: ' + error.message);
    $('error').dataset.kind = 'poll';
  }
  page.timer = setTimeout(refresh, kPollMs);
}

async function submit(event) {
  event.preventDefault();
  const result = $('submit-result');
  const body = {session: $('session').value};
  const steps = $('steps').value.split(',').map((s) => s.trim()).filter((s) => s.length > 0);
  if (steps.length) body.steps = steps;
  const params = $('params').value.trim();
  if (params) {
    try {
      body.params = JSON.parse(params);
    } catch (error) {
      result.textContent = 'parameters: not JSON (' + error.message + ')';
      return;
    }
  }
  $('submit').disabled = true;
  try {
    const job = await api('POST', '/jobs', body);
    result.textContent = 'job ' + job.id + ' queued';
  } catch (error) {
    result.textContent = 'refused: ' + error.message;
  } finally {
    $('submit').disabled = false;
  }
  refresh();
}

document.addEventListener('DOMContentLoaded', async () => {
  $('submit-form').addEventListener('submit', submit);
  $('token-form').addEventListener('submit', (event) => {
    event.preventDefault();
    useToken($('token').value.trim());
    showError('');
    refresh();
  });
  try {
    const ui = await api('GET', '/ui/info');
    if (ui.token_required && !page.token) {
      askForToken('');
      return;
    }
  } catch (error) {
    showError('cannot reach the service: ' + error.message);
  }
  refresh();
});
