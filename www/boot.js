// A classic script (not a module), so it runs even where the page's modules cannot load: opened
// as a file (file://), browsers refuse ES modules and workers, and the page would stay dead with
// no word. Here it says how to open it instead.
(function () {
  if (location.protocol !== 'file:') return;
  var box = document.getElementById('file-warning');
  if (!box) return;
  box.hidden = false;
  box.textContent = 'This page cannot run opened as a file (' + location.pathname.split('/').pop() + '): browsers do not ' +
    'load its modules and workers from file://. Serve it instead — in the spheremosaic folder run ' +
    '“npm run serve” (or “bash scripts/run.sh”) and open http://127.0.0.1:8080/. After that first visit it also ' +
    'works offline, and the browser can install it as an app.';
  document.body.dataset.state = 'error';
  // Nothing here can work, so nothing may look as if it would.
  var controls = document.querySelectorAll('main button, main input, main select');
  for (var i = 0; i < controls.length; i++) controls[i].disabled = true;
  var labels = document.querySelectorAll('main label.button');
  for (var j = 0; j < labels.length; j++) labels[j].classList.add('disabled');
})();
