// Small DOM helpers shared by the pages.

/** `el('a', {href: '#/'}, 'Home')`: an element with attributes (on* = listeners) and children. */
export function el(tag, attrs = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (v === undefined || v === null || v === false) continue;
    if (k.startsWith('on') && typeof v === 'function') e.addEventListener(k.slice(2), v);
    else if (k === 'class') e.className = v;
    else e.setAttribute(k, v === true ? '' : v);
  }
  for (const c of children.flat()) {
    if (c === undefined || c === null || c === false) continue;
    e.append(c instanceof Node ? c : String(c));
  }
  return e;
}

export function clear(node) { while (node.firstChild) node.firstChild.remove(); }

let toastTimer = null;
/** A short message at the bottom of the screen. */
export function toast(text, bad = false) {
  const t = document.getElementById('toast');
  t.textContent = text;
  t.className = `show${bad ? ' bad' : ''}`;
  clearTimeout(toastTimer);
  toastTimer = setTimeout(() => { t.className = ''; }, bad ? 6000 : 2500);
}

/** The breadcrumb trail in the top bar: [[label, href], …]. */
export function crumbs(items) {
  const c = document.getElementById('crumbs');
  clear(c);
  items.forEach(([label, href], i) => {
    if (i) c.append(' › ');
    c.append(href ? el('a', { href }, label) : label);
  });
}

/** An API timestamp (RFC 3339, UTC) in the reader's local time; the text itself if unparsable. */
export function localTime(iso) {
  if (!iso) return '';
  const d = new Date(iso);
  return Number.isNaN(d.getTime()) ? iso : d.toLocaleString();
}

/** Who an operator is to the reader: "you", or their name (display name, else user name). */
export function operatorName(operatorId, name, me) {
  if (operatorId === me.id) return 'you';
  return name || `user ${operatorId}`;
}
