// Parameters form built from the core's option table (mesher.optionTable()): one field per
// CLI option with its default, checked against the core's own range with the core's own
// words, so the form refuses what the core refuses before a run starts.
import { h } from './dom.js';

/**
 * Range a value of an option must lie in: the core's own (opt.min, opt.max from the option
 * table, the bounds SetOption checks). A table without them (an older core) falls back to
 * the "a..b" its help text states, else to what the option is: angles in [0, 180], counts
 * and sizes non-negative. The core checks again and its message is shown.
 */
export function optionRange(opt) {
  if (Number.isFinite(opt.min) && Number.isFinite(opt.max)) return { min: opt.min, max: opt.max };
  const name = opt.name || '';
  const def = typeof opt.default === 'number' ? opt.default : null;
  const stated = /(-?\d+(?:\.\d+)?)\s*\.\.\s*(-?\d+(?:\.\d+)?)/.exec(opt.help || '');
  if (stated) return { min: Number(stated[1]), max: Number(stated[2]) };
  if (/(^|-)angle($|-)/.test(name)) return { min: 0, max: 180 };
  if (def !== null && def < 0) return { min: -Infinity, max: Infinity };
  return { min: 0, max: Infinity };
}

/** Decimal numbers as the core's strtod reads them whole (plus 0x hex integers). */
const NUMBER_TEXT = /^[+-]?(?:(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|0[xX][0-9a-fA-F]+)$/;

/**
 * Checks one raw field value. Returns {value} (undefined = keep the default) or {error}.
 * The error is worded as the core's SetOption words it ("option max-cells: '0' is not a
 * number in [1, 2000000000]"), so the form and the core refuse the same values alike.
 */
export function parseOption(opt, raw) {
  const text = String(raw ?? '').trim();
  if (text === '') return { value: undefined };
  if (opt.kind === 'json') {
    try { return { value: JSON.parse(text) }; } catch (e) { return { error: `${opt.name}: not valid JSON (${e.message})` }; }
  }
  const integer = opt.kind === 'integer';
  const { min, max } = optionRange(opt);
  const x = NUMBER_TEXT.test(text) ? Number(text.replace(/^\+(?=0[xX])/, '')) : NaN;
  const ok = Number.isFinite(x) && (!integer || Number.isInteger(x)) && x >= min && x <= max;
  if (ok) return { value: x };
  const range = opt.range || `[${min}, ${max === Infinity ? '∞' : max}]`;
  return { error: `option ${opt.name}: '${text}' is not ${integer ? 'an integer' : 'a number'} in ${range}` };
}

/**
 * Builds the form.
 * @param {HTMLFormElement} form
 * @param {Array} table mesher.optionTable()
 * @returns {{read(): {options, errors, changedStages}, reset()}}
 */
export function buildParamsForm(form, table) {
  form.replaceChildren();
  form.noValidate = false;
  const fields = [];
  for (const opt of table) {
    const id = `opt-${opt.name}`;
    const input = makeInput(opt, id);
    const msg = h('div', { class: 'param-error' });
    input.addEventListener('input', () => {
      const r = parseOption(opt, input.value);
      input.setCustomValidity(r.error || '');
      msg.textContent = r.error || '';
    });
    form.append(h('div', { class: 'param', title: opt.help || '' },
      h('label', { for: id }, opt.name, h('span', { class: 'param-stage' }, opt.usedBy || '')),
      input, h('div', { class: 'param-help' }, opt.help || ''), msg));
    fields.push({ opt, input });
  }
  return {
    read() {
      const options = {}, errors = [], changedStages = new Set();
      for (const { opt, input } of fields) {
        const r = parseOption(opt, input.value);
        if (r.error) { errors.push(r.error); continue; }
        if (r.value === undefined || sameAsDefault(r.value, opt.default)) continue;
        options[opt.jsName] = r.value;
        if (opt.usedBy) changedStages.add(opt.usedBy);
      }
      return { options, errors, changedStages: [...changedStages] };
    },
    reset() {
      for (const { opt, input } of fields) {
        input.value = defaultText(opt);
        input.setCustomValidity('');
      }
      form.querySelectorAll('.param-error').forEach((e) => { e.textContent = ''; });
    },
  };
}

function makeInput(opt, id) {
  if (opt.kind === 'json') {
    return h('textarea', { id, name: opt.jsName, rows: 2, spellcheck: 'false', placeholder: 'JSON' }, defaultText(opt));
  }
  // Text, not type=number: a number field hides what was typed ("1e" reads as ""), so a
  // typo would silently become the default. parseOption checks the text itself.
  return h('input', {
    id, name: opt.jsName, type: 'text', inputmode: opt.kind === 'integer' ? 'numeric' : 'decimal',
    autocomplete: 'off', spellcheck: 'false', value: defaultText(opt),
    dataset: { kind: opt.kind },
    placeholder: opt.default === null || opt.default === undefined ? 'auto' : null,
  });
}

function defaultText(opt) {
  if (opt.default === null || opt.default === undefined) return '';
  return opt.kind === 'json' ? JSON.stringify(opt.default) : String(opt.default);
}

function sameAsDefault(v, def) {
  return JSON.stringify(v) === JSON.stringify(def);
}
