/* kinetrace report: draws the sections of report.html from the JSON in #kt-data with uPlot.
 *
 * Status for readers and tests: window.ktReport = {plots, expected, errors}; when done the body
 * carries data-kt-status ("ok" or "error"), data-kt-plots, data-kt-expected and data-kt-errors.
 * A chart counts as drawn once uPlot has called its draw hook. */
(function () {
  'use strict';

  var state = {plots: 0, expected: 0, errors: []};
  window.ktReport = state;

  var finished = false;

  // Records a problem; after the page has finished, also updates the status on <body>.
  function fail(message) {
    state.errors.push(String(message));
    if (finished) publish();
  }
  window.addEventListener('error', function (e) {
    fail((e && e.message ? e.message : 'script error') + (e && e.lineno ? ' (line ' + e.lineno + ')' : ''));
  });
  window.addEventListener('unhandledrejection', function (e) {
    fail('unhandled rejection: ' + (e && e.reason ? e.reason : '?'));
  });

  var COLORS = ['#1f77b4', '#d62728', '#2ca02c', '#ff7f0e', '#9467bd', '#8c564b', '#e377c2',
    '#17becf', '#bcbd22', '#7f7f7f'];
  var AXES = ['x', 'y', 'z'];
  var charts = [];

  function color(i) {
    return COLORS[i % COLORS.length];
  }

  function el(tag, className, text) {
    var e = document.createElement(tag);
    if (className) e.className = className;
    if (text !== undefined && text !== null) e.textContent = String(text);
    return e;
  }

  function fmt(v, digits) {
    if (v === null || v === undefined || typeof v !== 'number' || !isFinite(v)) return '\u2013';
    var d = digits === undefined ? 3 : digits;
    var a = Math.abs(v);
    if (a !== 0 && (a < 1e-3 || a >= 1e5)) {
      var parts = v.toExponential(d - 1).split('e');
      return String(Number(parts[0])) + 'e' + parts[1];
    }
    return String(Number(v.toPrecision(d)));
  }

  function section(title, intro) {
    var s = el('section', 'kt-section');
    s.appendChild(el('h2', null, title));
    if (intro) s.appendChild(el('p', 'kt-intro', intro));
    document.getElementById('kt-main').appendChild(s);
    return s;
  }

  function table(parent, headers, rows, rowClass) {
    var t = el('table', 'kt-table');
    var tr = el('tr');
    headers.forEach(function (h) { tr.appendChild(el('th', null, h)); });
    var thead = el('thead');
    thead.appendChild(tr);
    t.appendChild(thead);
    var tbody = el('tbody');
    rows.forEach(function (r, i) {
      var row = el('tr', rowClass ? rowClass(i) : null);
      r.forEach(function (c) { row.appendChild(el('td', null, c)); });
      tbody.appendChild(row);
    });
    t.appendChild(tbody);
    parent.appendChild(t);
    return t;
  }

  function widthFor(parent) {
    var w = parent.clientWidth || 900;
    return Math.max(320, Math.min(1100, w - 8));
  }

  // Creates one chart; `extraDraw` (optional) draws on the canvas after uPlot's own drawing.
  function plot(parent, title, opts, data, extraDraw) {
    var box = el('div', 'kt-plot');
    parent.appendChild(box);
    opts.title = title;
    opts.width = widthFor(parent);
    opts.height = opts.height || 300;
    var counted = false;
    opts.hooks = opts.hooks || {};
    // Tick labels and legend values that keep small numbers readable (uPlot's defaults round
    // 1e-4 to "0"); on log axes only the powers of ten are labelled.
    opts.axes = opts.axes || [{}, {}];
    opts.axes.forEach(function (ax, i) {
      if (ax.values) return;
      var scale = opts.scales && opts.scales[ax.scale || (i === 0 ? 'x' : 'y')];
      var log = scale && scale.distr === 3;
      ax.values = function (u, splits) {
        return splits.map(function (v) {
          if (v === null || v === undefined) return '';
          if (log) {
            var e = Math.log10(v);
            if (Math.abs(e - Math.round(e)) > 1e-6) return '';
          }
          return fmt(v);
        });
      };
    });
    opts.series.forEach(function (s) {
      if (!s.value) s.value = function (u, v) { return fmt(v, 4); };
    });
    var draws = [function (u) {
      if (extraDraw) {
        var ctx = u.ctx;
        ctx.save();
        ctx.beginPath();
        ctx.rect(u.bbox.left, u.bbox.top, u.bbox.width, u.bbox.height);
        ctx.clip();
        try {
          extraDraw(u, ctx);
        } finally {
          ctx.restore();
        }
      }
      if (!counted) {
        counted = true;
        state.plots++;
      }
    }];
    opts.hooks.draw = draws;
    var u = new uPlot(opts, data, box);
    charts.push({u: u, parent: parent});
    return u;
  }

  function pointsOnly() {
    return null;
  }

  function vline(u, ctx, x, stroke, dash) {
    if (x === null || x === undefined || !isFinite(x)) return;
    var px = u.valToPos(x, 'x', true);
    ctx.strokeStyle = stroke;
    ctx.lineWidth = 2 * (window.devicePixelRatio || 1);
    ctx.setLineDash(dash || []);
    ctx.beginPath();
    ctx.moveTo(px, u.bbox.top);
    ctx.lineTo(px, u.bbox.top + u.bbox.height);
    ctx.stroke();
    ctx.setLineDash([]);
  }

  function positiveOrNull(values) {
    return values.map(function (v) { return typeof v === 'number' && v > 0 ? v : null; });
  }

  function allPositive(values) {
    return values.length > 0 && values.every(function (v) { return typeof v === 'number' && v > 0; });
  }

  function unitLabel(name, unit) {
    return unit ? name + ' (' + unit + ')' : name;
  }

  // Series grouped by unit: [{unit, series: [...]}] in order of first appearance.
  function byUnit(series) {
    var groups = [];
    var index = {};
    series.forEach(function (s) {
      var key = s.unit || '';
      if (!(key in index)) {
        index[key] = groups.length;
        groups.push({unit: key, series: []});
      }
      groups[index[key]].series.push(s);
    });
    return groups;
  }

  // ---------------------------------------------------------------- section renderers

  var renderers = {};
  var plotCounts = {};

  plotCounts.decision = function () { return 0; };
  renderers.decision = function (d) {
    var s = section('Decision: systematic or random error');
    var overall = el('p', 'kt-verdict kt-verdict-' + String(d.overall).replace(/[^a-z]/gi, '').toLowerCase());
    overall.appendChild(el('span', 'kt-verdict-label', 'Overall verdict: '));
    overall.appendChild(el('strong', null, d.overall || 'none'));
    s.appendChild(overall);
    if (d.summary) s.appendChild(el('p', null, d.summary));
    [['Per camera', d.cameras, 'Camera'], ['Per landmark', d.landmarks, 'Landmark']].forEach(function (g) {
      if (!g[1] || !g[1].length) return;
      s.appendChild(el('h3', null, g[0]));
      table(s, [g[2], 'Verdict', 'Why'], g[1].map(function (v) { return [v.subject, v.verdict, v.why]; }),
        function (i) { return 'kt-row-' + String(g[1][i].verdict).replace(/[^a-z]/gi, '').toLowerCase(); });
    });
  };

  plotCounts.camera_residuals = function () { return 1; };
  renderers.camera_residuals = function (d) {
    var s = section('Reprojection residuals per camera',
      'Bias: the mean residual vector (x right, y down); RMS: root mean square residual length. ' +
      'A bias far from zero compared with the RMS points at a systematic error of that camera.');
    var names = d.cameras.map(function (c) { return c.camera; });
    var idx = names.map(function (_, i) { return i; });
    var n = names.length;
    plot(s, 'Residual bias and RMS per camera', {
      height: 280,
      scales: {x: {time: false, range: [-0.5, n - 0.5]}},
      axes: [
        {splits: function () { return idx; }, values: function (u, splits) {
          return splits.map(function (v) { return names[v] !== undefined ? names[v] : ''; });
        }},
        {label: 'pixels'}
      ],
      series: [
        {label: 'camera', value: function (u, v) { return v === null ? '' : names[v]; }},
        {label: 'RMS (px)', stroke: '#7f7f7f', fill: 'rgba(127,127,127,0.35)', points: {show: false},
          paths: uPlot.paths.bars({size: [0.5, 80]})},
        {label: 'bias x (px)', stroke: color(0), paths: pointsOnly, points: {show: true, size: 12, fill: color(0)}},
        {label: 'bias y (px)', stroke: color(1), paths: pointsOnly, points: {show: true, size: 12, fill: color(1)}}
      ]
    }, [idx, d.cameras.map(function (c) { return c.rms; }), d.cameras.map(function (c) { return c.bias_x; }),
      d.cameras.map(function (c) { return c.bias_y; })]);
    table(s, ['Camera', 'Bias x (px)', 'Bias y (px)', 'RMS (px)', 'Observations'], d.cameras.map(function (c) {
      return [c.camera, fmt(c.bias_x), fmt(c.bias_y), fmt(c.rms), String(c.n)];
    }));
  };

  var fieldSection = null;
  plotCounts.residual_field = function () { return 1; };
  renderers.residual_field = function (d) {
    if (!fieldSection) {
      fieldSection = section('Residual field per camera',
        'Mean residual vector per image cell (arrows, scaled per camera as given under each chart) over ' +
        'a heat map of its length. A rotation, a radial pattern or a uniform shift is systematic.');
    }
    var maxLen = 0;
    for (var i = 0; i < d.x.length; i++) {
      var len = Math.hypot(d.dx[i] || 0, d.dy[i] || 0);
      if (isFinite(len) && len > maxLen) maxLen = len;
    }
    var cell = Math.min(d.cell_w, d.cell_h);
    var scale = maxLen > 0 ? 0.45 * cell / maxLen : 1;
    var box = el('div', 'kt-field');
    fieldSection.appendChild(box);
    var w = Math.min(widthFor(fieldSection), 700);
    var h = Math.max(200, Math.min(600, Math.round(w * d.height / d.width)));
    plot(box, 'Camera ' + d.camera + ' (longest mean residual ' + fmt(maxLen) + ' px)', {
      width: w, height: h, legend: {show: false},
      scales: {x: {time: false, range: [0, d.width]}, y: {range: [0, d.height], dir: -1}},
      axes: [{label: 'image x (px)'}, {label: 'image y (px)'}],
      series: [{}, {label: 'cells', paths: pointsOnly, points: {show: false}}]
    }, [[0, d.width], [null, null]], function (u, ctx) {
      var dpr = window.devicePixelRatio || 1;
      for (var i = 0; i < d.x.length; i++) {
        var dx = d.dx[i], dy = d.dy[i];
        if (dx === null || dy === null || !d.n[i]) continue;
        var len = Math.hypot(dx, dy);
        var t = maxLen > 0 ? len / maxLen : 0;
        var x0 = u.valToPos(d.x[i] - d.cell_w / 2, 'x', true), x1 = u.valToPos(d.x[i] + d.cell_w / 2, 'x', true);
        var y0 = u.valToPos(d.y[i] - d.cell_h / 2, 'y', true), y1 = u.valToPos(d.y[i] + d.cell_h / 2, 'y', true);
        ctx.fillStyle = 'rgba(214,39,40,' + (0.08 + 0.5 * t).toFixed(3) + ')';
        ctx.fillRect(Math.min(x0, x1), Math.min(y0, y1), Math.abs(x1 - x0), Math.abs(y1 - y0));
        var cx = u.valToPos(d.x[i], 'x', true), cy = u.valToPos(d.y[i], 'y', true);
        var ex = u.valToPos(d.x[i] + dx * scale, 'x', true), ey = u.valToPos(d.y[i] + dy * scale, 'y', true);
        ctx.strokeStyle = '#1a1a1a';
        ctx.fillStyle = '#1a1a1a';
        ctx.lineWidth = 1.5 * dpr;
        ctx.beginPath();
        ctx.moveTo(cx, cy);
        ctx.lineTo(ex, ey);
        ctx.stroke();
        var ang = Math.atan2(ey - cy, ex - cx), head = Math.min(8 * dpr, 0.4 * Math.hypot(ex - cx, ey - cy));
        ctx.beginPath();
        ctx.moveTo(ex, ey);
        ctx.lineTo(ex - head * Math.cos(ang - 0.45), ey - head * Math.sin(ang - 0.45));
        ctx.lineTo(ex - head * Math.cos(ang + 0.45), ey - head * Math.sin(ang + 0.45));
        ctx.closePath();
        ctx.fill();
      }
    });
    box.appendChild(el('p', 'kt-caption', 'Arrows: 1 px of mean residual is drawn as ' + fmt(scale) +
      ' px of image; ' + d.x.length + ' cells.'));
  };

  plotCounts.autocorrelation = function () { return 1; };
  renderers.autocorrelation = function (d) {
    var s = section('Residual autocorrelation',
      'Autocorrelation of the residuals against lag. White (random) noise stays inside the \u00b1' +
      fmt(d.tolerance) + ' band (dashed); correlation beyond it at small lags means structure left in the residual.');
    var series = [{label: 'lag (s)'}];
    var data = [d.lag_s];
    d.series.forEach(function (r, i) {
      series.push({label: r.name, stroke: color(i), width: 1.5});
      data.push(r.values);
    });
    series.push({label: '+tolerance', stroke: '#555', dash: [6, 4]});
    series.push({label: '\u2212tolerance', stroke: '#555', dash: [6, 4]});
    data.push(d.lag_s.map(function () { return d.tolerance; }));
    data.push(d.lag_s.map(function () { return -d.tolerance; }));
    plot(s, 'Residual autocorrelation', {
      scales: {x: {time: false}},
      axes: [{label: 'lag (s)'}, {label: 'autocorrelation'}],
      series: series
    }, data);
  };

  var spectrumSection = null;
  plotCounts.spectrum = function () { return 1; };
  renderers.spectrum = function (d) {
    if (!spectrumSection) {
      spectrumSection = section('Amplitude spectra',
        'Amplitude spectrum of the raw signal (log axis) with the chosen cutoff frequency (red line).');
    }
    plot(spectrumSection, 'Spectrum ' + d.name + (d.cutoff !== null ? ' \u2013 cutoff ' + fmt(d.cutoff) + ' Hz' : ''), {
      scales: {x: {time: false}, y: {distr: 3}},
      axes: [{label: 'frequency (Hz)'}, {label: unitLabel('amplitude', d.unit)}],
      series: [{label: 'f (Hz)'}, {label: d.name, stroke: color(0), width: 1.5}]
    }, [d.f, positiveOrNull(d.a)], function (u, ctx) { vline(u, ctx, d.cutoff, '#d62728', [8, 4]); });
  };

  var gcvSection = null;
  plotCounts.gcv = function () { return 1; };
  renderers.gcv = function (d) {
    if (!gcvSection) {
      gcvSection = section('Generalised cross-validation',
        'GCV score against the smoothing parameter (log axes); the chosen parameter is the red line.');
    }
    var logScore = allPositive(d.score);
    plot(gcvSection, 'GCV ' + d.name + (d.chosen !== null ? ' \u2013 chosen ' + fmt(d.chosen) : ''), {
      scales: {x: {time: false, distr: 3}, y: logScore ? {distr: 3} : {}},
      axes: [{label: d.label}, {label: 'GCV score'}],
      series: [{label: d.label}, {label: 'GCV ' + d.name, stroke: color(4), width: 1.5}]
    }, [d.p, d.score], function (u, ctx) { vline(u, ctx, d.chosen, '#d62728', [8, 4]); });
  };

  var residualSection = null;
  plotCounts.residual_analysis = function () { return 1; };
  renderers.residual_analysis = function (d) {
    if (!residualSection) {
      residualSection = section('Residual analysis',
        'RMS difference between raw and filtered signal against the cutoff frequency, the straight line ' +
        'fitted to its high-frequency (noise) part, its intercept (the noise RMS, dotted) and the chosen cutoff (red line).');
    }
    var series = [{label: 'cutoff (Hz)'}, {label: unitLabel('RMS residual', d.unit), stroke: color(0), width: 1.5}];
    var data = [d.f, d.rms];
    if (d.intercept !== null) {
      series.push({label: 'noise line', stroke: '#555', dash: [6, 4]});
      data.push(d.f.map(function (f) { return d.intercept + (d.slope || 0) * f; }));
      series.push({label: 'noise RMS', stroke: '#999', dash: [2, 3]});
      data.push(d.f.map(function () { return d.intercept; }));
    }
    plot(residualSection, 'Residual analysis ' + d.name + (d.chosen !== null ? ' \u2013 cutoff ' + fmt(d.chosen) + ' Hz' : ''), {
      scales: {x: {time: false}},
      axes: [{label: 'cutoff frequency (Hz)'}, {label: unitLabel('RMS residual', d.unit)}],
      series: series
    }, data, function (u, ctx) { vline(u, ctx, d.chosen, '#d62728', [8, 4]); });
  };

  plotCounts.trajectories = function () { return 3; };
  renderers.trajectories = function (d) {
    var s = section('Trajectories',
      'Raw against smoothed position with the smoothed velocity and acceleration. Pick the marker and the axis; ' +
      'the three charts share the cursor.');
    var controls = el('div', 'kt-controls');
    var markerSel = el('select');
    markerSel.id = 'kt-marker';
    d.markers.forEach(function (m, i) {
      var o = el('option', null, m.name);
      o.value = String(i);
      markerSel.appendChild(o);
    });
    var axisSel = el('select');
    axisSel.id = 'kt-axis';
    AXES.forEach(function (a, i) {
      var o = el('option', null, a);
      o.value = String(i);
      axisSel.appendChild(o);
    });
    var l1 = el('label', null, 'Marker ');
    l1.appendChild(markerSel);
    var l2 = el('label', null, ' Axis ');
    l2.appendChild(axisSel);
    controls.appendChild(l1);
    controls.appendChild(l2);
    s.appendChild(controls);

    function column(m, key, axis) {
      var parts = m[key];
      return parts && parts[axis] ? parts[axis] : d.t.map(function () { return null; });
    }
    function datasets() {
      var m = d.markers[+markerSel.value], a = +axisSel.value;
      return [
        [d.t, column(m, 'raw', a), column(m, 'smoothed', a)],
        [d.t, column(m, 'velocity', a)],
        [d.t, column(m, 'acceleration', a)]
      ];
    }
    var sets = datasets();
    var sync = {key: 'kt-trajectories'};
    var specs = [
      ['Position', 'position (m)', [{label: 'raw (m)', stroke: '#999', width: 1, points: {show: false}},
        {label: 'smoothed (m)', stroke: color(0), width: 2}]],
      ['Velocity', 'velocity (m/s)', [{label: 'velocity (m/s)', stroke: color(2), width: 1.5}]],
      ['Acceleration', 'acceleration (m/s\u00b2)', [{label: 'acceleration (m/s\u00b2)', stroke: color(3), width: 1.5}]]
    ];
    var us = specs.map(function (spec, i) {
      return plot(s, spec[0], {
        height: 240,
        cursor: {sync: sync},
        scales: {x: {time: false}},
        axes: [{label: 'time (s)'}, {label: spec[1]}],
        series: [{label: 't (s)'}].concat(spec[2])
      }, sets[i]);
    });
    function update() {
      try {
        var next = datasets();
        us.forEach(function (u, i) { u.setData(next[i]); });
      } catch (e) {
        fail('trajectories: ' + (e && e.message ? e.message : e));
      }
    }
    markerSel.addEventListener('change', update);
    axisSel.addEventListener('change', update);
    // A link may preselect the marker and axis: report.html#marker=NAME&axis=y.
    var wanted = {};
    String(window.location.hash || '').replace(/^#/, '').split('&').forEach(function (kv) {
      var i = kv.indexOf('=');
      if (i > 0) wanted[decodeURIComponent(kv.slice(0, i))] = decodeURIComponent(kv.slice(i + 1));
    });
    var mi = d.markers.findIndex(function (m) { return m.name === wanted.marker; });
    var ai = AXES.indexOf(wanted.axis);
    if (mi >= 0) markerSel.value = String(mi);
    if (ai >= 0) axisSel.value = String(ai);
    if (mi >= 0 || ai >= 0) update();
    document.body.setAttribute('data-kt-trajectory',
      d.markers[+markerSel.value].name + ' ' + AXES[+axisSel.value]);
  };

  function timeSeriesGroups(d) {
    return byUnit(d.series).length;
  }

  function renderTimeSeries(d, title, intro, what) {
    var s = section(title, intro);
    byUnit(d.series).forEach(function (g) {
      var series = [{label: 't (s)'}];
      var data = [d.t];
      g.series.forEach(function (r, i) {
        series.push({label: r.name, stroke: color(i), width: 1.5});
        data.push(r.values);
      });
      plot(s, what + (g.unit ? ' (' + g.unit + ')' : ''), {
        height: 320,
        scales: {x: {time: false}},
        axes: [{label: 'time (s)'}, {label: g.unit || ''}],
        legend: {live: g.series.length <= 12},
        series: series
      }, data);
    });
  }

  plotCounts.joint_angles = timeSeriesGroups;
  renderers.joint_angles = function (d) {
    renderTimeSeries(d, 'Joint coordinates', 'Model coordinates over time; click a legend entry to hide or show it.',
      'Joint coordinates');
  };

  plotCounts.marker_errors = timeSeriesGroups;
  renderers.marker_errors = function (d) {
    renderTimeSeries(d, 'Marker errors of the fit',
      'Distance between each measured marker and its model counterpart after the fit, over time.',
      'Marker error');
  };

  plotCounts.sync_agreement = function () { return 1; };
  renderers.sync_agreement = function (d) {
    var s = section('Synchronisation from the footage',
      'How well each camera agrees with the others at every candidate offset of its video against ' +
      'the reference camera (mean capped distance of the tags both see; lower is better). The ' +
      'chosen offset is the deepest minimum; rivals nearly as deep would have made it ambiguous.');
    var series = [{label: 'offset (s)'}];
    var data = [d.t];
    d.series.forEach(function (r, i) {
      series.push({label: r.name, stroke: color(i), width: 1.5});
      data.push(r.values);
    });
    plot(s, 'Agreement against offset (px)', {
      height: 320,
      scales: {x: {time: false}},
      axes: [{label: 'frame_offset / fps (s)'}, {label: 'px'}],
      series: series
    }, data);
  };

  plotCounts.timings = function () { return 0; };
  renderers.timings = function (d) {
    var s = section('Stage timings');
    var total = d.stages.reduce(function (a, r) { return a + (typeof r.seconds === 'number' ? r.seconds : 0); }, 0);
    var rows = d.stages.map(function (r) {
      var share = total > 0 && typeof r.seconds === 'number' ? (100 * r.seconds / total).toFixed(1) + ' %' : '\u2013';
      return [r.stage, fmt(r.seconds, 4), share, r.detail];
    });
    rows.push(['total', fmt(total, 4), '100 %', '']);
    table(s, ['Stage', 'Time (s)', 'Share', 'Detail'], rows, function (i) {
      return i === rows.length - 1 ? 'kt-total' : null;
    });
  };

  // ---------------------------------------------------------------- main

  function finish() {
    if (state.errors.length === 0 && state.plots !== state.expected) {
      fail('drew ' + state.plots + ' of ' + state.expected + ' charts');
    }
    finished = true;
    publish();
  }

  function publish() {
    var ok = state.errors.length === 0;
    var body = document.body;
    body.setAttribute('data-kt-status', ok ? 'ok' : 'error');
    body.setAttribute('data-kt-plots', String(state.plots));
    body.setAttribute('data-kt-expected', String(state.expected));
    body.setAttribute('data-kt-errors', String(state.errors.length));
    var box = document.getElementById('kt-errors');
    if (box && !ok) {
      box.hidden = false;
      box.textContent = '';
      box.appendChild(el('strong', null, 'This report hit ' + state.errors.length + ' problem(s) while drawing:'));
      var list = el('ul');
      state.errors.forEach(function (m) { list.appendChild(el('li', null, m)); });
      box.appendChild(list);
    }
  }

  function main() {
    var data;
    try {
      data = JSON.parse(document.getElementById('kt-data').textContent);
    } catch (e) {
      fail('report data: ' + (e && e.message ? e.message : e));
      return;
    }
    var sections = Array.isArray(data.sections) ? data.sections : [];
    sections.forEach(function (sec) {
      var count = plotCounts[sec.kind];
      if (count) {
        try {
          state.expected += count(sec);
        } catch (e) {
          fail(sec.kind + ': ' + e.message);
        }
      }
    });
    if (typeof data.expected_plots === 'number' && data.expected_plots !== state.expected) {
      fail('the data calls for ' + data.expected_plots + ' charts, the page counts ' + state.expected);
    }
    if (Array.isArray(data.notes) && data.notes.length) {
      var notes = section('Notes');
      var ul = el('ul');
      data.notes.forEach(function (n) { ul.appendChild(el('li', null, n)); });
      notes.appendChild(ul);
    }
    sections.forEach(function (sec) {
      var render = renderers[sec.kind];
      if (!render) {
        fail('unknown section kind "' + sec.kind + '"');
        return;
      }
      try {
        render(sec);
      } catch (e) {
        fail(sec.kind + ': ' + (e && e.message ? e.message : e));
      }
    });
  }

  try {
    if (typeof uPlot !== 'function') throw new Error('uPlot is not loaded');
    main();
  } catch (e) {
    fail(e && e.message ? e.message : e);
  }
  // uPlot draws in a microtask after construction; timers run after those, so the draw hooks
  // have counted every chart by then.
  setTimeout(finish, 0);

  var resizeTimer = null;
  window.addEventListener('resize', function () {
    clearTimeout(resizeTimer);
    resizeTimer = setTimeout(function () {
      charts.forEach(function (c) {
        if (c.parent.className === 'kt-field') return;
        c.u.setSize({width: widthFor(c.parent), height: c.u.height});
      });
    }, 150);
  });
})();
