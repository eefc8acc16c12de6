// Parameters form built from the core's option table (mesher.optionTable()): one field per
// CLI option with its default, HTML validation plus a range check, so invalid values are
// refused before they reach the core.
import { h } from './dom.js';

/**
 * Range a value of an option must lie in. The option table has no range field, so it is
 * the "a..b" its help text states, else follows from what the option is: angles in
 * [0, 180], counts and sizes non-negative, unless the default itself is negative (then
 * only finiteness is checked). The core checks again and its message is shown.
 */
export function optionRange(opt) {
  const name = opt.name || '';
  const def = typeof opt.default === 'number' ? opt.default : null;
  const stated = /(-?\d+(?:\.\d+)?)\s*\.\.\s*(-?\d+(?:\.\d+)?)/.exec(opt.help || '');
  if (stated) return { min: Number(stated[1]), max: Number(stated[2]) };
  if (/(^|-)angle($|-)/.test(name)) return { min: 0, max: 180 };
  if (def !== null && def < 0) return { min: -Infinity, max: Infinity };
  return { min: 0, max: Infinity };
}

/**
 * Checks one raw field value. Returns {value} (undefined = keep the default) or {error}.
 */
export function parseOption(opt, raw) {
  const text = String(raw ?? '').trim();
  if (text === '') return { value: undefined };
  if (opt.kind === 'json') {
    try { return { value: JSON.parse(text) }; } catch (e) { return { error: `${opt.name}: not valid JSON (${e.message})` }; }
  }
  const x = Number(text);
  if (!Number.isFinite(x)) return { error: `${opt.name}: not a number` };
  if (opt.kind === 'integer' && !Number.isInteger(x)) return { error: `${opt.name}: must be an integer` };
  const { min, max } = optionRange(opt);
  if (x < min || x > max) {
    return { error: `${opt.name}: ${x} is out of range [${min}, ${max === Infinity ? '∞' : max}]` };
  }
  return { value: x };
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
  const { min, max } = optionRange(opt);
  return h('input', {
    id, name: opt.jsName, type: 'number', value: defaultText(opt),
    step: opt.kind === 'integer' ? '1' : 'any',
    min: Number.isFinite(min) ? min : null, max: Number.isFinite(max) ? max : null,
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
