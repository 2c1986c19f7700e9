// The results viewer (blocks view): reads window.BLOCKS_VIEW (view/data.js), shows its summary
// figures, filters, searches, sorts and pages its rows (50 a page), and opens a row's pictures,
// animation and JSON record (view/records.js, loaded at the first opening). Plain JavaScript.
(function () {
  'use strict';
  var PAGE = 50;
  var data = window.BLOCKS_VIEW;
  var $ = function (id) { return document.getElementById(id); };
  if (!data) {
    $('title').textContent = 'view/data.js is missing: run blocks view on this folder again';
    return;
  }
  var entries = data.entries;
  var summary = data.summary;
  var ERRORS = [['source_error', 'source'], ['target_error', 'target'], ['placement_error', 'placement vs gold']];
  var hasTilted = summary.tilted !== null;
  var hasSuccess = entries.some(function (e) { return e.success !== null && e.success !== undefined; });
  var hasDrift = entries.some(function (e) { return e.drift_max !== undefined; });
  var hasImages = entries.some(function (e) { return e.thumb || e.images.length; });
  var hasInstructions = entries.some(function (e) { return e.instruction; });
  entries.forEach(function (e, i) {
    e.order = i;
    e.search = (e.title + ' ' + e.instruction + ' ' + e.advice.map(function (a) { return a.text; }).join(' ')).toLowerCase();
  });

  function esc(s) {
    return String(s).replace(/[&<>"']/g, function (c) {
      return { '&': '&amp;', '<': '&lt;', '>': '&gt;', '"': '&quot;', "'": '&#39;' }[c];
    });
  }
  function fmt(v) { return v === null || v === undefined ? '–' : v.toFixed(2); }
  function median(v) {
    if (!v.length) return null;
    var s = v.slice().sort(function (a, b) { return a - b; }), m = s.length >> 1;
    return s.length % 2 ? s[m] : (s[m - 1] + s[m]) / 2;
  }
  function mean(v) { return v.length ? v.reduce(function (a, b) { return a + b; }, 0) / v.length : null; }

  // ---- header and summary figures (the whole folder; intervals by resampling moves) ----
  var kindName = { simulate: 'simulate', merge: 'merge', score: 'score --physics', 'whole-tasks': 'simulate --whole-tasks',
                   task: 'task', episode: 'episode', folders: 'folder of runs' }[data.kind] || data.kind;
  document.title = data.folder + ' · blocks ' + kindName;
  $('title').textContent = data.folder;
  var meta = [kindName];
  if (data.meta.models) meta.push('models ' + String(data.meta.models).split('/').filter(Boolean).pop());
  if (data.meta.predictions) meta.push('predictions ' + String(data.meta.predictions).split('/').pop());
  if (data.meta.split) meta.push('split ' + data.meta.split);
  if (data.meta.protocol) meta.push('protocol ' + data.meta.protocol);
  if (data.meta.merged_from) meta.push('merged from ' + data.meta.merged_from.length + ' shards');
  if (data.meta.partial) meta.push('partial');
  meta.push(entries.length + (entries[0] && entries[0].kind === 'move' ? ' moves' : ' episodes'));
  $('meta').textContent = meta.join(' · ');
  $('notes').innerHTML = data.notes.map(function (n) { return '<li>' + esc(n) + '</li>'; }).join('');

  var cards = [];
  ERRORS.forEach(function (q) {
    var f = summary[q[0]];
    if (!f) return;
    cards.push('<div class="card" id="card-' + q[0] + '"><h3>' + esc(q[1]) + ' error</h3><div class="figs">' +
      '<span class="k">median</span><span><span class="big">' + fmt(f.median) + '</span> <span class="ci">[' +
      fmt(f.median_ci95[0]) + ', ' + fmt(f.median_ci95[1]) + ']</span></span>' +
      '<span class="k">mean</span><span><span class="big">' + fmt(f.mean) + '</span> <span class="ci">[' +
      fmt(f.mean_ci95[0]) + ', ' + fmt(f.mean_ci95[1]) + ']</span></span></div></div>');
  });
  if (summary.success) {
    var rate = function (f) {
      return '<span class="big">' + f.mean.toFixed(1) + '%</span> <span class="ci">[' + f.mean_ci95[0].toFixed(1) + ', ' +
        f.mean_ci95[1].toFixed(1) + ']</span>';
    };
    cards.push('<div class="card" id="card-success"><h3>success</h3><div class="figs">' +
      '<span class="k" title="the gold block moved and at rest within 1 block length of the gold target">success</span><span>' +
      rate(summary.success) + '</span>' +
      '<span class="k" title="the gold block grasped">right block</span><span>' + rate(summary.right_block) + '</span></div></div>');
  }
  var counts = '<div class="card counts" id="card-counts"><h3>counts</h3><div class="figs">' +
    '<span class="k">advised</span><span class="big" id="count-advised">' + summary.advised + '</span>' +
    '<span class="k">fallen</span><span class="big" id="count-fallen">' + summary.fallen +
    (summary.blocks_fallen !== summary.fallen ? ' <span class="ci">(' + summary.blocks_fallen + ' blocks)</span>' : '') + '</span>' +
    (hasTilted ? '<span class="k">tilted</span><span class="big" id="count-tilted">' + summary.tilted + '</span>' : '') +
    '<span class="k">of</span><span class="big">' + summary.entries + '</span></div></div>';
  cards.push(counts);
  if (data.meta.error_cdf)
    cards.push('<div class="card"><h3>error CDF</h3><a href="' + esc(data.meta.error_cdf) + '"><img class="cdf" src="' +
               esc(data.meta.error_cdf) + '" alt="error CDF"></a></div>');
  $('summary').innerHTML = cards.join('');
  $('units').textContent = summary.source_error ?
    'Errors in block lengths (0.1524 m) from the gold coordinate; [95% interval] of the whole folder by resampling its ' +
    summary.source_error.units + ' ' + summary.unit + '.' : '';

  // ---- filters ----
  function fillSelect(id, key) {
    var values = {};
    entries.forEach(function (e) { if (e[key] !== '' && e[key] !== undefined) values[e[key]] = (values[e[key]] || 0) + 1; });
    var keys = Object.keys(values).sort(function (a, b) { return a.localeCompare(b, undefined, { numeric: true }); });
    var sel = $(id);
    keys.forEach(function (k) {
      var o = document.createElement('option');
      o.value = k;
      o.textContent = k + ' (' + values[k] + ')';
      sel.appendChild(o);
    });
    if (keys.length < 2) sel.parentNode.classList.add('hidden');
  }
  fillSelect('protocol', 'protocol');
  fillSelect('models', 'models');
  fillSelect('task', 'task');
  if (!hasTilted) {
    Array.prototype.forEach.call($('physics').options, function (o) {
      if (o.value === 'tilted' || o.value === 'either') o.remove();
    });
  }
  if (!entries.some(function (e) { return e.advised; })) $('advised').parentNode.classList.add('hidden');
  if (!hasSuccess) $('success').parentNode.classList.add('hidden');
  if (!hasInstructions) $('search').placeholder = 'words of the row title';

  var state = { page: 0, sort: 'order', up: true };
  function errorsOf(e, which) {
    if (which !== 'any') return e[which] === null ? [] : [e[which]];
    return ERRORS.map(function (q) { return e[q[0]]; }).filter(function (v) { return v !== null; });
  }
  function filtered() {
    var words = $('search').value.toLowerCase().split(/\s+/).filter(Boolean);
    var min = parseFloat($('min-error').value);
    var which = $('error-of').value, adv = $('advised').value, phys = $('physics').value;
    var proto = $('protocol').value, models = $('models').value, task = $('task').value, won = $('success').value;
    var out = entries.filter(function (e) {
      for (var i = 0; i < words.length; ++i) if (e.search.indexOf(words[i]) < 0) return false;
      if (!isNaN(min) && min > 0) {
        var v = errorsOf(e, which);
        if (!v.length || Math.max.apply(null, v) < min) return false;
      }
      if (adv === 'yes' && !e.advised) return false;
      if (adv === 'no' && e.advised) return false;
      var fell = e.fallen > 0, tilt = (e.tilted || 0) > 0;
      if (phys === 'fallen' && !fell) return false;
      if (phys === 'tilted' && !tilt) return false;
      if (phys === 'either' && !fell && !tilt) return false;
      if (phys === 'clean' && (fell || tilt)) return false;
      if (proto && e.protocol !== proto) return false;
      if (models && e.models !== models) return false;
      if (task && e.task !== task) return false;
      if (won === 'yes' && e.success !== true) return false;
      if (won === 'no' && e.success !== false) return false;
      if (won === 'wrong-block' && e.right_block !== false) return false;
      return true;
    });
    var key = state.sort, sign = state.up ? 1 : -1;
    out.sort(function (a, b) {
      var x = a[key], y = b[key];
      if (key === 'title') return sign * String(x).localeCompare(String(y), undefined, { numeric: true }) || a.order - b.order;
      var nx = x === null || x === undefined, ny = y === null || y === undefined;
      if (nx || ny) return nx === ny ? a.order - b.order : nx ? 1 : -1;  // rows without the figure last
      return sign * (x - y) || a.order - b.order;
    });
    return out;
  }

  // ---- the table ----
  var columns = [];
  if (hasImages) columns.push({ key: null, label: '', cls: 'nosort' });
  columns.push({ key: 'order', label: entries[0] && entries[0].kind === 'move' ? 'move' : 'episode' });
  ERRORS.forEach(function (q) { columns.push({ key: q[0], label: q[1], num: true }); });
  if (hasDrift) columns.push({ key: 'drift_max', label: 'worst drift', num: true });
  if (hasSuccess) columns.push({ key: 'success', label: 'success', num: true });
  columns.push({ key: 'fallen', label: 'fallen', num: true });
  if (hasTilted) columns.push({ key: 'tilted', label: 'tilted', num: true });
  $('head').innerHTML = columns.map(function (c, i) {
    return '<th data-col="' + i + '" class="' + (c.num ? 'num ' : '') + (c.key ? '' : 'nosort') + '"' +
      (c.key ? ' data-sort="' + c.key + '" title="sort by ' + esc(c.label || 'file order') + '"' : '') + '>' +
      esc(c.label) + ' <span class="arrow"></span></th>';
  }).join('');
  Array.prototype.forEach.call($('head').children, function (th) {
    if (!th.dataset.sort) return;
    th.addEventListener('click', function () {
      if (state.sort === th.dataset.sort) state.up = !state.up;
      else { state.sort = th.dataset.sort; state.up = th.dataset.sort === 'order' || th.dataset.sort === 'title'; }
      state.page = 0;
      render();
    });
  });

  function highlight(text, words) {
    var h = esc(text);
    words.forEach(function (w) {
      var re = new RegExp('(' + esc(w).replace(/[.*+?^${}()|[\]\\]/g, '\\$&') + ')', 'gi');
      h = h.replace(re, '<mark>$1</mark>');
    });
    return h;
  }
  function adviceHtml(e, words) {
    return e.advice.map(function (a) {
      return '<div class="advice"><span class="about">' + esc(a.about) + '</span>' + highlight(a.text, words) + '</div>';
    }).join('');
  }
  function tags(e) {
    var t = '';
    if (e.fallen > 0) t += '<span class="tag fallen">' + e.fallen + ' fell</span>';
    if ((e.tilted || 0) > 0) t += '<span class="tag tilted">' + e.tilted + ' tilted</span>';
    if (e.animation) t += '<span class="tag anim">animation</span>';
    return t;
  }

  var shown = [];
  function pagerHtml(pages) {
    var first = state.page * PAGE;
    return '<button type="button" class="prev"' + (state.page === 0 ? ' disabled' : '') + '>&larr; previous</button>' +
      '<span class="info">page <b class="page-no">' + (pages ? state.page + 1 : 0) + '</b> of ' + pages +
      (shown.length ? ' · rows ' + (first + 1) + '–' + Math.min(first + PAGE, shown.length) : '') + '</span>' +
      '<button type="button" class="next"' + (state.page >= pages - 1 ? ' disabled' : '') + '>next &rarr;</button>';
  }
  function render() {
    shown = filtered();
    var pages = Math.ceil(shown.length / PAGE);
    if (state.page >= pages) state.page = Math.max(0, pages - 1);
    var words = $('search').value.toLowerCase().split(/\s+/).filter(Boolean);
    var rows = shown.slice(state.page * PAGE, state.page * PAGE + PAGE).map(function (e) {
      var h = '<tr data-order="' + e.order + '">';
      if (hasImages)
        h += '<td class="thumb">' + (e.thumb ? '<img loading="lazy" src="' + esc(e.thumb) + '" alt="' + esc(e.title) + '">' :
             '<div class="none">no image</div>') + '</td>';
      h += '<td><div class="title">' + highlight(e.title, words) + '</div>' +
           (e.instruction ? '<div class="instruction">' + highlight(e.instruction, words) + '</div>' : '') +
           adviceHtml(e, words) + '<div>' + tags(e) + '</div></td>';
      ERRORS.forEach(function (q) { h += '<td class="num">' + fmt(e[q[0]]) + '</td>'; });
      if (hasDrift) h += '<td class="num">' + fmt(e.drift_max) + '</td>';
      if (hasSuccess)
        h += '<td class="num success">' + (e.success === null || e.success === undefined ? '–' : e.success ? 'yes' :
             e.right_block ? 'no' : 'no (wrong block)') + '</td>';
      h += '<td class="num">' + e.fallen + '</td>';
      if (hasTilted) h += '<td class="num">' + (e.tilted === undefined ? '–' : e.tilted) + '</td>';
      return h + '</tr>';
    });
    $('body').innerHTML = rows.join('');
    ['pager-top', 'pager-bottom'].forEach(function (id) { $(id).innerHTML = pagerHtml(pages); });
    Array.prototype.forEach.call($('head').children, function (th) {
      th.querySelector('.arrow').textContent = th.dataset.sort === state.sort ? (state.up ? '▲' : '▼') : '';
    });
    // Figures of the rows shown (all pages): plain median and mean.
    var parts = ['<b id="shown-count">' + shown.length + '</b> of ' + entries.length + ' shown'];
    ERRORS.forEach(function (q) {
      var v = shown.map(function (e) { return e[q[0]]; }).filter(function (x) { return x !== null; });
      if (v.length) parts.push(q[1] + ' median <b>' + fmt(median(v)) + '</b> mean <b>' + fmt(mean(v)) + '</b>');
    });
    $('shown').innerHTML = parts.join(' · ');
  }
  function refilter() { state.page = 0; render(); }
  ['search', 'min-error'].forEach(function (id) { $(id).addEventListener('input', refilter); });
  ['error-of', 'advised', 'physics', 'success', 'protocol', 'models', 'task'].forEach(function (id) {
    $(id).addEventListener('change', refilter);
  });
  $('reset').addEventListener('click', function () {
    $('search').value = '';
    $('min-error').value = '';
    ['error-of', 'advised', 'physics', 'success', 'protocol', 'models', 'task'].forEach(function (id) { $(id).selectedIndex = 0; });
    state.sort = 'order';
    state.up = true;
    refilter();
  });
  ['pager-top', 'pager-bottom'].forEach(function (id) {
    $(id).addEventListener('click', function (ev) {
      var b = ev.target.closest('button');
      if (!b || b.disabled) return;
      state.page += b.classList.contains('next') ? 1 : -1;
      render();
      if (id === 'pager-bottom') $('controls').scrollIntoView();
    });
  });

  // ---- a row's pictures, animation and record ----
  var open = -1;  // position in `shown` of the row open
  var records = null;
  function withRecords(then) {
    if (records || window.BLOCKS_VIEW_RECORDS) { records = records || window.BLOCKS_VIEW_RECORDS; then(); return; }
    var s = document.createElement('script');
    s.src = 'view/records.js';
    s.onload = function () { records = window.BLOCKS_VIEW_RECORDS || []; then(); };
    s.onerror = function () { records = []; then(); };
    document.head.appendChild(s);
  }
  function showDetail(pos) {
    if (pos < 0 || pos >= shown.length) return;
    open = pos;
    var e = shown[pos];
    $('detail-title').textContent = e.title;
    var h = '';
    if (e.instruction) h += '<p class="instruction"><b>Instruction:</b> ' + esc(e.instruction) + '</p>';
    h += adviceHtml(e, []);
    h += '<table class="figs"><tr>' + ERRORS.map(function (q) {
      return '<td>' + esc(q[1]) + ' error <b>' + fmt(e[q[0]]) + '</b></td>';
    }).join('') + (e.drift_max !== undefined ? '<td>worst drift <b>' + fmt(e.drift_max) + '</b></td>' : '') +
      '<td>fallen <b>' + e.fallen + '</b></td>' + (e.tilted !== undefined ? '<td>tilted <b>' + e.tilted + '</b></td>' : '') +
      '<td>models <b>' + esc(e.models || '–') + '</b></td><td>protocol <b>' + esc(e.protocol || '–') + '</b></td></tr></table>';
    h += '<div class="pictures">';
    var names = e.images.length === 2 ? ['before the move', 'after the move'] : ['the episode: before (top) and after'];
    e.images.forEach(function (src, i) {
      h += '<figure><a href="' + esc(src) + '" target="_blank"><img class="sheet" src="' + esc(src) + '" alt="' +
           esc(names[i] || src) + '"></a><figcaption>' + esc(names[i] || '') + ' · <a href="' + esc(src) +
           '" target="_blank">' + esc(src) + '</a></figcaption></figure>';
    });
    if (e.animation)
      h += '<figure><a href="' + esc(e.animation) + '" target="_blank"><img class="gif" id="detail-animation" src="' +
           esc(e.animation) + '" alt="the move in physics"></a><figcaption>the move in physics · <a href="' +
           esc(e.animation) + '" target="_blank">' + esc(e.animation) + '</a></figcaption></figure>';
    if (!e.images.length && !e.animation) h += '<p class="ci">No pictures in this folder for this row.</p>';
    h += '</div><h3>Record <span class="ci">(' + esc(e.record_where) + ')</span>' +
         (e.record_file ? ' · <a href="' + esc(e.record_file) + '" target="_blank">' + esc(e.record_file) + '</a>' : '') +
         '</h3><pre id="detail-record">loading…</pre>';
    $('detail-body').innerHTML = h;
    $('detail').hidden = false;
    $('detail-prev').disabled = pos === 0;
    $('detail-next').disabled = pos === shown.length - 1;
    withRecords(function () {
      if (open !== pos) return;
      var r = records[e.record];
      $('detail-record').textContent = r === undefined ? 'view/records.js is missing: run blocks view again' :
        JSON.stringify(r, null, 2);
    });
  }
  function closeDetail() { $('detail').hidden = true; $('detail-body').innerHTML = ''; open = -1; }
  $('body').addEventListener('click', function (ev) {
    var tr = ev.target.closest('tr');
    if (!tr) return;
    var order = +tr.dataset.order;
    for (var i = 0; i < shown.length; ++i) if (shown[i].order === order) return showDetail(i);
  });
  $('detail-close').addEventListener('click', closeDetail);
  $('detail-prev').addEventListener('click', function () { showDetail(open - 1); });
  $('detail-next').addEventListener('click', function () { showDetail(open + 1); });
  $('detail').addEventListener('click', function (ev) { if (ev.target === $('detail')) closeDetail(); });
  document.addEventListener('keydown', function (ev) {
    if ($('detail').hidden) return;
    if (ev.key === 'Escape') closeDetail();
    else if (ev.key === 'ArrowLeft') showDetail(open - 1);
    else if (ev.key === 'ArrowRight') showDetail(open + 1);
  });
  render();
})();
